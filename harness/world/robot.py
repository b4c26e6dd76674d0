"""Robot model: a pinocchio kinematic model plus a collision-sphere body model, described by data.

A robot is an entry of a registry of YAML files in ``harness/world/robots/`` (docs/design.md §2-3); adding
an arm is adding a file. Each file names a URDF shipped with ``pybullet_data``, the joints to lock
(the Panda's fingers, held open), the grasp frame, a nominal start configuration, the collision
spheres per link (fitted by ``tools/fit_spheres.py``) and the link pairs self-collision ignores.

The sphere model is what CHOMP's obstacle term sums over (Zucker et al. 2013, §III; docs/design.md §5):
the optimizer needs each sphere's centre and its Jacobian at every waypoint, so the kinematics are
also exported as plain arrays (:class:`KinematicChain`) for compiled kernels.
"""

from __future__ import annotations

import functools
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import yaml

from harness.errors import BadInputError
from harness.world.meshes import pybullet_data_path

ROBOTS_DIR = Path(__file__).with_name("robots")
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class KinematicChain:
    """Arrays of a serial chain of revolute joints, for kernels that do their own kinematics.

    World pose of joint ``i``: ``T_i = T_parent(i) @ placement[i] @ Rot(axis[i], q[i])``
    with ``T_-1 = I`` (the base frame is the world frame).
    """

    parent: np.ndarray           # int (n,), parent joint index, -1 = base
    placement: np.ndarray        # (n,4,4) joint frame in its parent joint frame at q=0
    axis: np.ndarray             # (n,3) unit rotation axis in the joint frame
    sphere_joint: np.ndarray     # int (S,), joint each sphere moves with (-1 = fixed to the base)
    sphere_offset: np.ndarray    # (S,3) sphere centre in that joint's frame
    sphere_radius: np.ndarray    # (S,)
    grasp_joint: int             # joint the grasp frame is attached to
    grasp_placement: np.ndarray  # (4,4) grasp frame in that joint's frame


def _skew_batch(v: np.ndarray) -> np.ndarray:
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


class Robot:
    """A fixed-base arm with its collision spheres (see the module docstring).

    Parameters
    ----------
    spec : dict
        The parsed robot data file.
    source : str
        Where ``spec`` came from, for error messages.
    """

    def __init__(self, spec: dict, source: str = "<dict>"):
        try:
            self.name: str = spec["name"]
            self.urdf_path: str = str(pybullet_data_path() / spec["urdf"])
            full = pin.buildModelFromUrdf(self.urdf_path)
            locked = dict(spec.get("locked_joints") or {})
            q_ref = pin.neutral(full)
            lock_ids = []
            for jname, value in locked.items():
                jid = full.getJointId(jname)
                if jid >= full.njoints:
                    raise BadInputError(f"{source}: locked joint {jname!r} is not in {spec['urdf']}")
                q_ref[full.joints[jid].idx_q] = float(value)
                lock_ids.append(jid)
            self.model = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full
            for extra in spec.get("extra_frames") or []:
                self._add_frame(extra, source)
            self._per_thread = threading.local()   # each thread's pinocchio Data: see `data`
            self.n_dof: int = self.model.nq
            if self.model.nv != self.n_dof:
                raise BadInputError(f"{source}: only revolute/prismatic joints are supported")
            self.joint_names: list[str] = [self.model.names[i] for i in range(1, self.model.njoints)]
            self.lower: np.ndarray = self.model.lowerPositionLimit.copy()
            self.upper: np.ndarray = self.model.upperPositionLimit.copy()
            self.nominal: np.ndarray = np.asarray(spec["nominal"], dtype=float)
            if self.nominal.shape != (self.n_dof,):
                raise BadInputError(f"{source}: nominal has {self.nominal.size} values, the robot {self.n_dof} joints")
            self.grasp_frame: str = spec["grasp_frame"]
            self._grasp_fid = self._frame_id(self.grasp_frame, source)

            links, centers, radii = [], [], []
            for link, rows in (spec.get("spheres") or {}).items():
                self._frame_id(link, source)
                for row in rows:
                    links.append(link)
                    centers.append(row[:3])
                    radii.append(row[3])
            if not links:
                raise BadInputError(f"{source}: the robot has no collision spheres")
            self.sphere_link: tuple[str, ...] = tuple(links)
            self.sphere_center_local: np.ndarray = np.asarray(centers, dtype=float)
            self.sphere_radius: np.ndarray = np.asarray(radii, dtype=float)
            elbow = spec["elbow_sphere"]
            self.elbow_sphere: int = self._sphere_index(elbow["link"], int(elbow["index"]), source)
            self.self_collision_ignore: frozenset[tuple[str, str]] = frozenset(
                tuple(sorted(p)) for p in (spec.get("self_collision_ignore") or [])
            )
            self.collision_links: tuple[str, ...] = tuple(spec["collision_links"])
            # links that may touch the grasped target during the approach (harness.world.contact)
            self.allowed_target_contact: tuple[str, ...] = tuple(spec.get("allowed_target_contact") or ())
            unknown = [link for link in self.allowed_target_contact if link not in self.collision_links]
            if unknown:
                raise BadInputError(f"{source}: allowed_target_contact names links that are not collision links: {unknown}")
        except KeyError as exc:
            raise BadInputError(f"{source}: robot data file lacks the key {exc.args[0]!r}") from None
        self.spec = spec
        self._sphere_fid = [int(self.model.getFrameId(n)) for n in self.sphere_link]
        self.chain: KinematicChain = self._build_chain()
        # per-sphere joint (pinocchio index, 0 = universe) and centre in that joint's frame
        self._sj = self.chain.sphere_joint + 1
        self._soff = self.chain.sphere_offset

    # ------------------------------------------------------------------ construction helpers
    @property
    def data(self) -> pin.Data:
        """This thread's pinocchio ``Data`` of :attr:`model`.

        Every kinematics call writes into it (and a frame placement or Jacobian read after
        ``computeJointJacobians`` depends on what the last call wrote), so threads sharing the
        process's one robot (a dask worker running runs side by side) each get their own.
        """
        try:
            return self._per_thread.data
        except AttributeError:
            self._per_thread.data = self.model.createData()
            return self._per_thread.data

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.pop("_per_thread")   # a thread-local does not pickle; it is rebuilt empty
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._per_thread = threading.local()

    def _add_frame(self, extra: dict, source: str) -> None:
        """A fixed frame the URDF lacks (e.g. the grasp point of an arm shipped without a hand):
        ``{name, parent: <link>, xyz: [..], rpy: [..]}``."""
        from scipy.spatial.transform import Rotation

        m = self.model
        parent = self._frame_id(extra["parent"], source)
        pf = m.frames[parent]
        local = pin.SE3(Rotation.from_euler("xyz", extra.get("rpy", [0, 0, 0])).as_matrix(),
                        np.asarray(extra.get("xyz", [0, 0, 0]), dtype=float))
        m.addFrame(pin.Frame(extra["name"], pf.parentJoint, parent, pf.placement * local, pin.FrameType.OP_FRAME))

    def _frame_id(self, name: str, source: str) -> int:
        fid = self.model.getFrameId(name)
        if fid >= self.model.nframes:
            raise BadInputError(f"{source}: frame {name!r} is not in the robot model")
        return fid

    def _sphere_index(self, link: str, k: int, source: str) -> int:
        idx = [i for i, n in enumerate(self.sphere_link) if n == link]
        if not 0 <= k < len(idx):
            raise BadInputError(f"{source}: elbow sphere {link}[{k}] does not exist")
        return idx[k]

    def _build_chain(self) -> KinematicChain:
        m = self.model
        n = self.n_dof
        parent = np.array([m.parents[i] - 1 for i in range(1, m.njoints)], dtype=np.int64)
        placement = np.stack([m.jointPlacements[i].homogeneous for i in range(1, m.njoints)])
        # the joint's motion subspace in its own frame is its axis (any joint type pinocchio parses)
        d = m.createData()
        pin.computeJointJacobians(m, d, pin.neutral(m))
        axis = np.zeros((n, 3))
        for i in range(1, m.njoints):
            col = pin.getJointJacobian(m, d, i, pin.ReferenceFrame.LOCAL)[:, m.joints[i].idx_v]
            if np.linalg.norm(col[:3]) > 1e-12 or abs(np.linalg.norm(col[3:]) - 1) > 1e-9:
                raise BadInputError(f"{self.name}: joint {m.names[i]!r} is not revolute")
            axis[i - 1] = col[3:]
        sj, soff = [], []
        for fid, c in zip(self._sphere_fid, self.sphere_center_local):
            f = m.frames[fid]
            sj.append(f.parentJoint - 1)
            soff.append(f.placement.act(c))
        g = m.frames[self._grasp_fid]
        return KinematicChain(
            parent=parent, placement=placement, axis=axis,
            sphere_joint=np.array(sj, dtype=np.int64), sphere_offset=np.array(soff),
            sphere_radius=self.sphere_radius.copy(),
            grasp_joint=int(g.parentJoint - 1), grasp_placement=g.placement.homogeneous.copy(),
        )

    # ------------------------------------------------------------------ kinematics
    def _fk(self, q) -> None:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n_dof,):
            raise ValueError(f"{self.name}: expected a configuration of {self.n_dof} values, got shape {q.shape}")
        pin.forwardKinematics(self.model, self.data, q)

    def _joint_rt(self) -> tuple[np.ndarray, np.ndarray]:
        R = np.stack([M.rotation for M in self.data.oMi])
        p = np.stack([M.translation for M in self.data.oMi])
        return R, p

    def sphere_centers(self, q) -> np.ndarray:
        """World centres of the collision spheres at ``q``, (S,3)."""
        self._fk(q)
        R, p = self._joint_rt()
        return np.einsum("sij,sj->si", R[self._sj], self._soff) + p[self._sj]

    def sphere_jacobians(self, q) -> np.ndarray:
        """d centre / d q of every sphere, (S,3,n), world axes."""
        q = np.asarray(q, dtype=float)
        pin.computeJointJacobians(self.model, self.data, q)
        R, p = self._joint_rt()
        c = np.einsum("sij,sj->si", R[self._sj], self._soff) + p[self._sj]
        J = np.zeros((self.model.njoints, 6, self.n_dof))
        for i in range(1, self.model.njoints):
            J[i] = pin.getJointJacobian(self.model, self.data, i, LWA)
        Js = J[self._sj]
        # a point rigidly attached at r = c - p_joint moves with v + omega x r
        return Js[:, :3] - _skew_batch(c - p[self._sj]) @ Js[:, 3:]

    def frame_pose(self, q, frame: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """World rotation (3,3) and position (3,) of ``frame`` (default: the grasp frame)."""
        self._fk(q)
        fid = self._grasp_fid if frame is None else self._frame_id(frame, self.name)
        M = pin.updateFramePlacement(self.model, self.data, fid)
        return M.rotation.copy(), M.translation.copy()

    def frame_jacobian(self, q, frame: str | None = None) -> np.ndarray:
        """(6,n) Jacobian of ``frame``, LOCAL_WORLD_ALIGNED, rows [v; omega]."""
        fid = self._grasp_fid if frame is None else self._frame_id(frame, self.name)
        q = np.asarray(q, dtype=float)
        return pin.computeFrameJacobian(self.model, self.data, q, fid, LWA).copy()

    def link_poses(self, q) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World (R, p) of every collision link's frame (the hulls of meshes.link_hulls live there)."""
        self._fk(q)
        out = {}
        for link in self.collision_links:
            M = pin.updateFramePlacement(self.model, self.data, self.model.getFrameId(link))
            out[link] = (M.rotation.copy(), M.translation.copy())
        return out

    def clip(self, q) -> np.ndarray:
        return np.clip(np.asarray(q, dtype=float), self.lower, self.upper)

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, n_dof={self.n_dof}, spheres={len(self.sphere_radius)})"


def available_robots() -> list[str]:
    """Names of the robot data files shipped in ``harness/world/robots``."""
    return sorted(p.stem for p in ROBOTS_DIR.glob("*.yaml"))


def robot_spec(name: str) -> dict:
    path = ROBOTS_DIR / f"{name}.yaml"
    if not path.is_file():
        raise BadInputError(f"unknown robot {name!r}; available robots: {', '.join(available_robots()) or 'none'}")
    return yaml.safe_load(path.read_text())


@functools.cache
def load_robot(name: str = "panda") -> Robot:
    """The robot ``name`` from its data file (one instance per process)."""
    return Robot(robot_spec(name), source=str(ROBOTS_DIR / f"{name}.yaml"))
