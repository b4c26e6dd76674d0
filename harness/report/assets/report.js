// report.html's interactive parts (issue 18 item 4), inlined by harness/report/html.py: sortable
// tables, the per-situation browser and an animated 3-D view drawn on a 2-D canvas (no library,
// no server: the robot's kinematic chain and the chosen trajectories travel as JSON in the page,
// and the collision spheres are placed by forward kinematics here).
"use strict";

// ---------------------------------------------------------------------------------------------
// Sortable tables: click a header to sort by it, again to reverse. Cells sort by data-v (a number)
// when they carry one, else by their text; rows without a value go last.
// ---------------------------------------------------------------------------------------------
function cellKey(td) {
  const v = td.getAttribute("data-v");
  if (v !== null && v !== "") return { num: true, v: parseFloat(v) };
  const t = td.textContent.trim();
  const n = parseFloat(t);
  if (t !== "" && t !== "–" && !isNaN(n) && /^[-+]?[0-9.]/.test(t)) return { num: true, v: n };
  return { num: false, v: t === "–" ? null : t };
}

function sortTable(table, col) {
  const body = table.tBodies[0];
  const rows = Array.from(body.rows);
  const dir = table.getAttribute("data-sort-col") === String(col) && table.getAttribute("data-sort-dir") === "asc"
    ? "desc" : "asc";
  const sign = dir === "asc" ? 1 : -1;
  rows.sort((a, b) => {
    const ka = cellKey(a.cells[col]), kb = cellKey(b.cells[col]);
    if (ka.v === null || (ka.num && isNaN(ka.v))) return 1;
    if (kb.v === null || (kb.num && isNaN(kb.v))) return -1;
    if (ka.num && kb.num) return sign * (ka.v - kb.v);
    return sign * String(ka.v).localeCompare(String(kb.v));
  });
  rows.forEach((r) => body.appendChild(r));
  table.setAttribute("data-sort-col", String(col));
  table.setAttribute("data-sort-dir", dir);
  Array.from(table.tHead.rows[0].cells).forEach((th, i) => {
    th.setAttribute("aria-sort", i === col ? (dir === "asc" ? "ascending" : "descending") : "none");
  });
}

function makeSortable(table) {
  Array.from(table.tHead.rows[0].cells).forEach((th, i) => {
    th.addEventListener("click", () => sortTable(table, i));
    th.title = "sort by this column";
  });
}

// ---------------------------------------------------------------------------------------------
// Small linear algebra: 4x4 matrices as flat row-major arrays.
// ---------------------------------------------------------------------------------------------
function mat(rows) { return [].concat(...rows); }
function mul(a, b) {
  const o = new Array(16).fill(0);
  for (let i = 0; i < 4; i++) for (let j = 0; j < 4; j++) {
    let s = 0;
    for (let k = 0; k < 4; k++) s += a[4 * i + k] * b[4 * k + j];
    o[4 * i + j] = s;
  }
  return o;
}
function rot(axis, angle) {  // Rodrigues, as a 4x4 transform
  const [x, y, z] = axis, c = Math.cos(angle), s = Math.sin(angle), t = 1 - c;
  return [t * x * x + c, t * x * y - s * z, t * x * z + s * y, 0,
          t * x * y + s * z, t * y * y + c, t * y * z - s * x, 0,
          t * x * z - s * y, t * y * z + s * x, t * z * z + c, 0, 0, 0, 0, 1];
}
function apply(m, p) {
  return [m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3],
          m[4] * p[0] + m[5] * p[1] + m[6] * p[2] + m[7],
          m[8] * p[0] + m[9] * p[1] + m[10] * p[2] + m[11]];
}
function quatMatrix(q) {  // (x, y, z, w) -> 3x3 as rows
  const [x, y, z, w] = q;
  return [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
          [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
          [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]];
}

// World centres of the robot's spheres at q: T_i = T_parent(i) placement_i Rot(axis_i, q_i).
function sphereCentres(robot, q) {
  const T = [];
  for (let i = 0; i < robot.parent.length; i++) {
    const parent = robot.parent[i] < 0 ? mat([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]) : T[robot.parent[i]];
    T.push(mul(mul(parent, mat(robot.placement[i])), rot(robot.axis[i], q[i])));
  }
  return robot.sphere_offset.map((off, s) => {
    const j = robot.sphere_joint[s];
    return j < 0 ? off.slice() : apply(T[j], off);
  });
}

// ---------------------------------------------------------------------------------------------
// The 3-D view: an orbiting perspective camera, shapes as shaded polygons and spheres, drawn far
// to near (painter's algorithm).
// ---------------------------------------------------------------------------------------------
const LIGHT = (() => { const l = [0.4, -0.5, 0.8], n = Math.hypot(...l); return l.map((v) => v / n); })();

function boxFaces(size, position, quat) {
  const R = quatMatrix(quat), h = size.map((v) => v / 2);
  const corner = (sx, sy, sz) => {
    const local = [sx * h[0], sy * h[1], sz * h[2]];
    return [0, 1, 2].map((r) => position[r] + R[r][0] * local[0] + R[r][1] * local[1] + R[r][2] * local[2]);
  };
  const c = {};
  for (const sx of [-1, 1]) for (const sy of [-1, 1]) for (const sz of [-1, 1]) c[`${sx}${sy}${sz}`] = corner(sx, sy, sz);
  const faces = [
    ["-1-1-1", "1-1-1", "11-1", "-11-1"], ["-1-11", "1-11", "111", "-111"],
    ["-1-1-1", "1-1-1", "1-11", "-1-11"], ["-11-1", "11-1", "111", "-111"],
    ["-1-1-1", "-11-1", "-111", "-1-11"], ["1-1-1", "11-1", "111", "1-11"]];
  return faces.map((f) => f.map((k) => c[k]));
}

function cylinderFaces(radius, height, position, quat, n = 18) {
  const R = quatMatrix(quat);
  const at = (a, z) => {
    const local = [radius * Math.cos(a), radius * Math.sin(a), z];
    return [0, 1, 2].map((r) => position[r] + R[r][0] * local[0] + R[r][1] * local[1] + R[r][2] * local[2]);
  };
  const faces = [], top = [], bottom = [];
  for (let i = 0; i < n; i++) {
    const a0 = (2 * Math.PI * i) / n, a1 = (2 * Math.PI * (i + 1)) / n;
    faces.push([at(a0, -height / 2), at(a1, -height / 2), at(a1, height / 2), at(a0, height / 2)]);
    top.push(at(a0, height / 2));
    bottom.push(at(a0, -height / 2));
  }
  faces.push(top, bottom);
  return faces;
}

function shapeFaces(p) {
  return p.type === "box" ? boxFaces(p.size, p.position, p.orientation)
    : cylinderFaces(p.radius, p.height, p.position, p.orientation);
}

class View3D {
  constructor(canvas, robot) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.robot = robot;
    this.azimuth = -2.2;  // from behind the robot's left shoulder, looking over it at the table
    this.elevation = 0.5;
    this.distance = 2.4;
    this.target = [0.35, 0.0, 0.25];
    this.scene = null;
    this.frames = [];
    this.frame = 0;
    let drag = null;
    canvas.addEventListener("mousedown", (e) => { drag = [e.clientX, e.clientY]; });
    window.addEventListener("mouseup", () => { drag = null; });
    window.addEventListener("mousemove", (e) => {
      if (!drag) return;
      this.azimuth -= (e.clientX - drag[0]) * 0.01;
      this.elevation = Math.max(-0.2, Math.min(1.4, this.elevation + (e.clientY - drag[1]) * 0.01));
      drag = [e.clientX, e.clientY];
      this.draw();
    });
    canvas.addEventListener("wheel", (e) => {
      e.preventDefault();
      this.distance = Math.max(0.8, Math.min(6, this.distance * (e.deltaY > 0 ? 1.1 : 0.9)));
      this.draw();
    }, { passive: false });
  }

  // scene: the situation's table/target/obstacles; trajectory: (T, n) joint values or null
  show(scene, start, trajectory) {
    this.scene = scene;
    const path = trajectory && trajectory.length ? trajectory : [start];
    this.frames = path.map((q) => sphereCentres(this.robot, q));
    this.frame = 0;
    const t = scene.target.position;
    this.target = [t[0] * 0.6, t[1] * 0.6, 0.25];
    // the floor is where the table's legs stand; the robot's base (z = 0) sits on a mount above it
    const top = scene.table.position[2] + scene.table.size[2] / 2;
    this.floor = Math.min(0, top) - 0.55;
    this.draw();
  }

  project(p) {
    const ca = Math.cos(this.azimuth), sa = Math.sin(this.azimuth);
    const ce = Math.cos(this.elevation), se = Math.sin(this.elevation);
    const eye = [this.target[0] + this.distance * ce * ca, this.target[1] + this.distance * ce * sa,
                 this.target[2] + this.distance * se];
    const f = [this.target[0] - eye[0], this.target[1] - eye[1], this.target[2] - eye[2]];
    const fn = Math.hypot(...f), fw = f.map((v) => v / fn);
    let right = [fw[1], -fw[0], 0];
    const rn = Math.hypot(...right) || 1;
    right = right.map((v) => v / rn);
    const up = [right[1] * fw[2] - right[2] * fw[1], right[2] * fw[0] - right[0] * fw[2], right[0] * fw[1] - right[1] * fw[0]];
    const d = [p[0] - eye[0], p[1] - eye[1], p[2] - eye[2]];
    const z = d[0] * fw[0] + d[1] * fw[1] + d[2] * fw[2];
    const x = d[0] * right[0] + d[1] * right[1] + d[2] * right[2];
    const y = d[0] * up[0] + d[1] * up[1] + d[2] * up[2];
    const focal = this.canvas.height * 1.3;
    const zz = Math.max(z, 0.05);
    return { x: this.canvas.width / 2 + (focal * x) / zz, y: this.canvas.height / 2 - (focal * y) / zz, z: zz,
             scale: focal / zz, eye };
  }

  shade(rgb, normal) {
    const k = 0.45 + 0.55 * Math.abs(normal[0] * LIGHT[0] + normal[1] * LIGHT[1] + normal[2] * LIGHT[2]);
    return `rgb(${rgb.map((v) => Math.round(v * k)).join(",")})`;
  }

  // large quads are cut into patches, so that sorting by depth orders them well against the spheres
  subdivide(faces) {
    const out = [];
    for (const f of faces) {
      const len = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);
      if (f.length !== 4) { out.push(f); continue; }
      const nu = Math.min(8, Math.ceil(len(f[0], f[1]) / 0.12)), nv = Math.min(8, Math.ceil(len(f[1], f[2]) / 0.12));
      if (nu * nv <= 1) { out.push(f); continue; }
      const at = (u, v) => [0, 1, 2].map((k) => (1 - u) * (1 - v) * f[0][k] + u * (1 - v) * f[1][k] + u * v * f[2][k] + (1 - u) * v * f[3][k]);
      for (let i = 0; i < nu; i++) for (let j = 0; j < nv; j++) {
        out.push([at(i / nu, j / nv), at((i + 1) / nu, j / nv), at((i + 1) / nu, (j + 1) / nv), at(i / nu, (j + 1) / nv)]);
      }
    }
    return out;
  }

  polygons(faces, rgb, items) {
    for (const f of this.subdivide(faces)) {
      const a = f[0], b = f[1], c = f[2];
      const u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]], v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
      const n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
      const nn = Math.hypot(...n) || 1;
      const pts = f.map((p) => this.project(p));
      const depth = pts.reduce((s, p) => s + p.z, 0) / pts.length;
      items.push({ depth, draw: (ctx) => {
        ctx.beginPath();
        pts.forEach((p, i) => (i ? ctx.lineTo(p.x, p.y) : ctx.moveTo(p.x, p.y)));
        ctx.closePath();
        ctx.fillStyle = this.shade(rgb, n.map((x) => x / nn));
        ctx.fill();
        ctx.strokeStyle = ctx.fillStyle;  // hides the seams between patches
        ctx.stroke();
      } });
    }
  }

  draw() {
    const ctx = this.ctx, W = this.canvas.width, H = this.canvas.height;
    const sky = ctx.createLinearGradient(0, 0, 0, H);
    sky.addColorStop(0, "#eef3f8");
    sky.addColorStop(1, "#c9d3dc");
    ctx.fillStyle = sky;
    ctx.fillRect(0, 0, W, H);
    if (!this.scene) return;
    const items = [];
    const floor = this.floor;
    // floor grid
    ctx.strokeStyle = "rgba(60,70,80,0.25)";
    for (let g = -1.0; g <= 1.5001; g += 0.25) {
      for (const line of [[[g, -1.2, floor], [g, 1.2, floor]], [[-1.0, g - 0.25, floor], [1.5, g - 0.25, floor]]]) {
        const a = this.project(line[0]), b = this.project(line[1]);
        ctx.beginPath(); ctx.moveTo(a.x, a.y); ctx.lineTo(b.x, b.y); ctx.stroke();
      }
    }
    const s = this.scene, tb = s.table;
    const top = tb.position[2] + tb.size[2] / 2, bottom = tb.position[2] - tb.size[2] / 2;
    this.polygons(shapeFaces(tb), [176, 132, 92], items);
    // table legs down to the floor
    for (const sx of [-1, 1]) for (const sy of [-1, 1]) {
      const x = tb.position[0] + sx * (tb.size[0] / 2 - 0.04), y = tb.position[1] + sy * (tb.size[1] / 2 - 0.04);
      this.polygons(boxFaces([0.05, 0.05, bottom - floor], [x, y, (bottom + floor) / 2], [0, 0, 0, 1]), [120, 90, 62], items);
    }
    // the robot's mount: a pedestal from the floor to its base at z = 0, and a base plate
    this.polygons(boxFaces([0.22, 0.22, -floor - 0.02], [0, 0, (floor - 0.02) / 2], [0, 0, 0, 1]), [90, 96, 104], items);
    this.polygons(boxFaces([0.3, 0.3, 0.02], [0, 0, -0.01], [0, 0, 0, 1]), [70, 74, 80], items);
    this.polygons(shapeFaces(s.target), [40, 150, 70], items);
    for (const o of s.obstacles) this.polygons(shapeFaces(o), [200, 80, 70], items);
    // the robot's spheres at the current waypoint, and the path of its last sphere so far
    const centres = this.frames[Math.min(this.frame, this.frames.length - 1)] || [];
    centres.forEach((c, i) => {
      const p = this.project(c), r = this.robot.sphere_radius[i] * p.scale;
      items.push({ depth: p.z, draw: (ctx) => {
        const g = ctx.createRadialGradient(p.x - r / 3, p.y - r / 3, r / 8, p.x, p.y, r);
        g.addColorStop(0, "#fff4e0");
        g.addColorStop(1, "#d9822b");
        ctx.beginPath(); ctx.arc(p.x, p.y, Math.max(r, 0.5), 0, 2 * Math.PI); ctx.fillStyle = g; ctx.fill();
      } });
    });
    items.sort((a, b) => b.depth - a.depth);
    items.forEach((it) => it.draw(ctx));
    if (this.frames.length > 1) {
      const last = this.robot.sphere_radius.length - 1;
      ctx.strokeStyle = "rgba(30,60,200,0.8)";
      ctx.lineWidth = 2;
      ctx.beginPath();
      this.frames.slice(0, this.frame + 1).forEach((f, i) => {
        const p = this.project(f[last]);
        i ? ctx.lineTo(p.x, p.y) : ctx.moveTo(p.x, p.y);
      });
      ctx.stroke();
      ctx.lineWidth = 1;
    }
    ctx.fillStyle = "#333";
    ctx.font = "12px sans-serif";
    ctx.fillText(`waypoint ${Math.min(this.frame, this.frames.length - 1) + 1} / ${this.frames.length}` +
                 "  ·  drag to turn, wheel to zoom", 10, H - 10);
  }

  step() {
    if (this.frames.length > 1) {
      this.frame = (this.frame + 1) % (this.frames.length + 8);  // a short pause at the goal
      this.draw();
    }
  }
}

// ---------------------------------------------------------------------------------------------
// The per-situation browser
// ---------------------------------------------------------------------------------------------
function fmt(v, d = 3) { return v === null || v === undefined ? "–" : Number(v).toFixed(d); }
function esc(s) { return String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]); }
function choiceLabel(c) {
  if (c.excluded) return "excluded";  // no goal of the situation had a usable run
  return c.yaw_index >= 0 ? `goal ${c.yaw_index}` : c.yaw_index === -1 ? "trajectory" : "expectation";
}

function initExplorer(data) {
  const expSel = document.getElementById("explore-experiment");
  const sitSel = document.getElementById("explore-situation");
  const methodSel = document.getElementById("explore-method");
  const view = new View3D(document.getElementById("explore-canvas"), data.robot);
  data.experiments.forEach((e, i) => expSel.add(new Option(e.name, String(i))));

  const situation = () => data.experiments[+expSel.value].situations[+sitSel.value];

  function showMethod() {
    const s = situation(), c = s.choices[+methodSel.value];
    const traj = c && c.run ? data.trajectories[c.run] : null;
    view.show(s.scene, s.start, traj);
    document.getElementById("explore-caption").textContent = c
      ? `${c.method}: ${choiceLabel(c)}, loss over min ${fmt(c.loss, 2)} %, status ${c.status}` +
        (traj ? "" : " (no trajectory stored for this choice: the start is shown)")
      : "";
  }

  function showSituation() {
    const s = situation();
    const goals = document.getElementById("explore-goals");
    goals.tBodies[0].innerHTML = s.goals.map((g, i) =>
      `<tr><td data-v="${i + 1}">${i + 1}</td><td data-v="${g.yaw_index}">${g.yaw_index}</td>` +
      `<td data-v="${g.yaw}">${fmt((g.yaw * 180) / Math.PI, 1)}</td>` +
      `<td data-v="${g.cost === null ? "" : g.cost}">${fmt(g.cost, 4)}</td><td class="l">${esc(g.status)}</td></tr>`).join("");
    const choices = document.getElementById("explore-choices");
    choices.tBodies[0].innerHTML = s.choices.map((c) =>
      `<tr><td class="l">${esc(c.method)}</td><td class="l">${choiceLabel(c)}</td>` +
      `<td data-v="${c.loss === null ? "" : c.loss}">${fmt(c.loss, 2)}</td>` +
      `<td data-v="${c.cost === null ? "" : c.cost}">${fmt(c.cost, 4)}</td><td class="l">${esc(c.status)}</td>` +
      `<td>${c.run ? "yes" : "–"}</td></tr>`).join("");
    methodSel.innerHTML = "";
    s.choices.forEach((c, i) => methodSel.add(new Option(`${c.method} (${choiceLabel(c)})`, String(i))));
    const render = document.getElementById("explore-render");
    const fig = s.render ? document.getElementById(s.render) : null;
    const img = fig ? fig.querySelector("img") : null;
    render.innerHTML = img ? `<img alt="render of ${esc(s.id)}" src="${img.src}">` +
      `<p class="meta">the render of this situation's chosen trajectory (<code>figures/${esc(s.render)}</code>)</p>`
      : "<p class='meta'>No render was made of this situation (the report renders one test situation per experiment).</p>";
    showMethod();
  }

  function fillSituations() {
    sitSel.innerHTML = "";
    data.experiments[+expSel.value].situations.forEach((s, i) => {
      sitSel.add(new Option(`${s.id} (${s.goals.length} goals)` + (s.render ? " · rendered" : ""), String(i)));
    });
    showSituation();
  }

  expSel.addEventListener("change", fillSituations);
  sitSel.addEventListener("change", showSituation);
  methodSel.addEventListener("change", showMethod);
  fillSituations();
  setInterval(() => view.step(), 120);
  return view;
}

document.addEventListener("DOMContentLoaded", () => {
  document.querySelectorAll("table.sortable").forEach(makeSortable);
  const node = document.getElementById("explore-data");
  if (node) window.harnessExplorer = initExplorer(JSON.parse(node.textContent));
});
