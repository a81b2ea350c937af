"""Regenerate the shipped arms' models from the manufacturers' meshes: ``ur3``, ``ur5``, ``panda``.

The source is PyPI's ``example-robot-data`` 6.0.0 (``cmeel.prefix/share/example-robot-data/
robots/``): ros-industrial's ``ur_description`` and Franka's ``panda_description``. Each arm is
written to ``models/<arm>.urdf`` with its meshes under ``models/meshes/<arm>/``.

**ur3** keeps the kinematics of ``models/ur3_cylinders.urdf`` (the UR3 DH table). The joint
limits, tool frames and transmissions stay those of ``models/ur3_cylinders.urdf`` (the UR3 DH table, the
UR3's own torque and speed limits); only the links' geometry and inertia come from the meshes:

- each link's meshes are moved from the ROS link frame into the DH link frame of
  ``ur3_cylinders.urdf`` (the constant pose between the two frames on the same body, found from both
  models at q = 0 and checked at random configurations to 1e-9 m);
- visual: the COLLADA meshes as OBJ, one file per colour, drawn with that colour (the files'
  linear diffuse colours in sRGB; Drake's renderers and proximity ignore ``.dae``);
- collision: the STL meshes as convex pieces Drake uses (``drake:declare_convex``): the convex
  hull where a link is nearly convex, a convex decomposition (CoACD, seeded) where it is not;
- the tool pointer on the flange (``tool_pointer_*``) stays as ``ur3_cylinders.urdf`` has it;
- inertia: Universal Robots' published masses and centres of mass (DH frame i), with rotational
  inertia from the collision pieces at uniform density scaled to the mass.

**ur5** and **panda** keep the upstream URDF's kinematics, limits and inertias (the UR5's are its
own: 150/150/150/28/28/28 N m; the Panda's are Franka's); their meshes are converted the same way
in the upstream link frames. The Panda's fingers are welded shut (a 7-joint arm; the hand's
geometry stays) and every arm joint gets a transmission (Drake makes its actuators from them). A
4 cm tool pointer like the UR3's is added on the UR5's flange (``tool0``).

Run from the repository root, in an environment with the converter's tools
(``pip install example-robot-data==6.0.0 trimesh pycollada coacd fast-simplification``)::

    python3 models/tools/make_arm_models.py all        # or: ur3, ur5, panda
    python3 models/tools/make_arm_models.py all --perception-only   # the cameras' meshes alone

Each arm's ``meshes/<arm>/perception/`` holds the visual meshes decimated to a tenth of their
faces: the station's cameras render those in place of the visual ones (the arm is drawn in a
camera only to know what it hides; its own pixels are dropped by their labels).

The output is deterministic for the same inputs and tool versions.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import pathlib
import sys
import textwrap
import xml.etree.ElementTree as ET

import numpy as np

MODELS = pathlib.Path(__file__).resolve().parents[1]
LINKS = ("base_link", "shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link",
         "wrist_3_link")
MESH_NAMES = dict(zip(LINKS, ("base", "shoulder", "upperarm", "forearm", "wrist1", "wrist2", "wrist3")))
ROS_BASE = "base"  # ros-industrial's DH base frame (base_link turned by pi about z)
# Universal Robots' published UR3 masses (kg) and centres of mass in DH frame i (m), links 1..6
UR_MASSES = (2.0, 3.42, 1.26, 0.8, 0.8, 0.35)
UR_COMS_DH = ((0, -0.02, 0), (0.13, 0, 0.1157), (0.05, 0, 0.0238), (0, 0, 0.01), (0, 0, 0.01), (0, 0, -0.02))
BASE_MASS = 2.0  # the base is welded: its mass only loads the mounting
HULL_RATIO = 1.2  # a link whose convex hull is at most this much larger than the link is one convex piece
SIMPLIFY_FACES = 8000  # visual meshes above this many faces per colour are decimated to it
# the cameras' copies of the visual meshes (meshes/<arm>/perception/): this fraction of each file's
# faces, at least PERCEPTION_MIN_FACES; the cameras draw the arm only to know what it hides
PERCEPTION_RATIO = 0.1
PERCEPTION_MIN_FACES = 100


def _rpy(r, p, y) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _origin(element) -> np.ndarray:
    X = np.eye(4)
    origin = element.find("origin")
    if origin is not None:
        X[:3, :3] = _rpy(*map(float, origin.get("rpy", "0 0 0").split()))
        X[:3, 3] = list(map(float, origin.get("xyz", "0 0 0").split()))
    return X


def _about(axis, angle) -> np.ndarray:
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    X = np.eye(4)
    X[:3, :3] = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    return X


def link_poses(urdf: ET.Element, base: str, q: dict) -> dict:
    """Every link's pose in the frame of link ``base`` at joint positions ``q`` (name -> rad)."""
    joints = {j.find("child").get("link"): j for j in urdf.findall("joint")}
    parents = {child: j.find("parent").get("link") for child, j in joints.items()}

    def in_root(link):
        if link not in joints:
            return np.eye(4)
        joint = joints[link]
        X = in_root(parents[link]) @ _origin(joint)
        if joint.get("type") in ("revolute", "continuous"):
            X = X @ _about(list(map(float, joint.find("axis").get("xyz").split())), q.get(joint.get("name"), 0.0))
        return X

    X_root_base = in_root(base)
    return {link.get("name"): np.linalg.solve(X_root_base, in_root(link.get("name"))) for link in urdf.findall("link")}


def frame_offsets(ours: ET.Element, ros: ET.Element, *, seed: int = 0, trials: int = 200) -> dict:
    """Per link, the pose of the ROS link frame in our DH link frame (constant on the body)."""
    names = [j.get("name") for j in ours.findall("joint") if j.get("type") == "revolute"]
    zero = dict.fromkeys(names, 0.0)
    X_ours, X_ros = link_poses(ours, "base_link", zero), link_poses(ros, ROS_BASE, zero)
    offsets = {link: np.linalg.solve(X_ours[link], X_ros[link]) for link in LINKS}
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(trials):
        q = dict(zip(names, rng.uniform(-np.pi, np.pi, len(names))))
        X_ours, X_ros = link_poses(ours, "base_link", q), link_poses(ros, ROS_BASE, q)
        for link in LINKS:
            worst = max(worst, float(np.abs(X_ours[link] @ offsets[link] - X_ros[link]).max()))
    if worst > 1e-9:
        raise SystemExit(f"the ROS UR3 does not move as ur3_cylinders.urdf does (worst frame error {worst:.3g})")
    print(f"frames: the ROS links sit on ur3_cylinders.urdf's links to {worst:.1e} at {trials} random configurations")
    return offsets


def _visual_groups(path: pathlib.Path, X: np.ndarray):
    """(rgba, mesh) per colour of a COLLADA file, moved by X."""
    import trimesh  # lazy: trimesh is this tool's own dependency (not the package's); --help runs without it

    scene = trimesh.load(str(path))
    groups: dict = {}
    for mesh in scene.dump():
        rgba = tuple(int(c) for c in mesh.visual.material.main_color) if hasattr(mesh.visual, "material") else (190,) * 4
        groups.setdefault(rgba, []).append(trimesh.Trimesh(mesh.vertices, mesh.faces, process=False))
    out = []
    for rgba, meshes in sorted(groups.items()):
        mesh = trimesh.util.concatenate(meshes)
        mesh.apply_transform(X)
        mesh.merge_vertices()
        if len(mesh.faces) > SIMPLIFY_FACES:
            mesh = mesh.simplify_quadric_decimation(face_count=SIMPLIFY_FACES)
        out.append((rgba, mesh))
    return out


def _srgb(linear) -> np.ndarray:
    """sRGB of linear colour components (the COLLADA files' diffuse colours are linear)."""
    c = np.asarray(linear, dtype=float)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055)


def _kept_pieces(folder: pathlib.Path, name: str):
    import trimesh  # lazy: trimesh is this tool's own dependency (not the package's); --help runs without it

    files = sorted(folder.glob(f"{name}_*.obj"), key=lambda f: int(f.stem.rsplit("_", 1)[1]))
    if not files:
        raise SystemExit(f"--reuse-collision: no {name}_*.obj in {folder}")
    return [trimesh.load(str(f), force="mesh") for f in files], f"{len(files)} convex pieces (kept)"


def _convex_pieces(path: pathlib.Path, X: np.ndarray, seed: int):
    import trimesh  # lazy: trimesh is this tool's own dependency (not the package's); --help runs without it

    mesh = trimesh.load(str(path), force="mesh")
    mesh.apply_transform(X)
    hull = mesh.convex_hull
    solid = abs(mesh.volume)  # a signed volume: close enough for the nearly closed meshes here
    if hull.volume <= HULL_RATIO * solid:
        return [hull], "hull"
    import coacd  # lazy: CoACD is this tool's own dependency, needed only for a mesh its hull does not fit

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(mesh.vertices, mesh.faces), threshold=0.04, max_convex_hull=8, seed=seed)
    return [trimesh.Trimesh(v, f).convex_hull for v, f in parts], f"{len(parts)} convex pieces (CoACD)"


def _inertia(pieces, mass: float) -> np.ndarray:
    """Rotational inertia (3x3, kg m^2) about the pieces' centroid at uniform density of total ``mass``."""
    volume = sum(p.volume for p in pieces)
    centroid = sum(p.volume * p.center_mass for p in pieces) / volume
    inertia = np.zeros((3, 3))
    for p in pieces:
        d = p.center_mass - centroid
        inertia += p.moment_inertia * (mass / volume) + (mass * p.volume / volume) * (d @ d * np.eye(3) - np.outer(d, d))
    return inertia


def _sub(parent, tag, **attributes):
    element = ET.SubElement(parent, tag)
    for key, value in attributes.items():
        element.set(key, value)
    return element


def _vec(values) -> str:
    return " ".join(f"{v:.9g}" for v in values)


def _robots_root() -> pathlib.Path:
    """example-robot-data's ``robots`` folder."""
    try:
        files = importlib.metadata.distribution("example-robot-data").files or []
    except importlib.metadata.PackageNotFoundError:
        raise SystemExit("example-robot-data is not installed: pip install example-robot-data==6.0.0") from None
    for file in files:
        if str(file).endswith("ur_description/urdf/ur3_robot.urdf"):
            return pathlib.Path(file.locate()).resolve().parents[2]
    raise SystemExit("example-robot-data has no ur_description/urdf/ur3_robot.urdf")


SOURCE_NOTE = """# The {arm} meshes

`visual/*.obj` and `collision/*.obj` are made by `models/tools/make_arm_models.py` from the meshes
of {upstream}, as redistributed by PyPI's `example-robot-data` {version} (`robots/{folder}/`; its
licence: `LICENSE.example-robot-data` beside this file).

The visual files are the COLLADA meshes, split by colour (the files' linear colours in sRGB), in
{frames} and decimated to at most {faces} faces per colour; the collision files are convex hulls
and convex decompositions (CoACD) of the STL meshes, in the same frames.
"""


def _write_source_note(out: pathlib.Path, **fields) -> None:
    distribution = importlib.metadata.distribution("example-robot-data")
    licence = next((f for f in distribution.files or [] if f.name.upper().startswith("LICENSE")), None)
    if licence is not None:
        (out / "LICENSE.example-robot-data").write_text(pathlib.Path(licence.locate()).read_text(encoding="utf-8"),
                                                        encoding="utf-8")
    (out / "SOURCE.md").write_text(SOURCE_NOTE.format(version=distribution.version, faces=SIMPLIFY_FACES, **fields),
                                   encoding="utf-8")


def _add_visuals(link: ET.Element, groups, out: pathlib.Path, stem: str, arm: str) -> int:
    """Write each colour's mesh as ``visual/<stem>_<k>.obj`` and add it to ``link``; the faces written."""
    faces = 0
    for k, (rgba, mesh) in enumerate(groups):
        file = out / "visual" / f"{stem}_{k}.obj"
        mesh.export(str(file), file_type="obj", include_normals=True, include_color=False, include_texture=False)
        visual = _sub(link, "visual", name=f"{stem}_visual_{k}")
        _sub(_sub(visual, "geometry"), "mesh", filename=f"package://fml_drake_models/meshes/{arm}/visual/{file.name}")
        _sub(_sub(visual, "material"), "color", rgba=_vec(np.r_[_srgb(np.array(rgba[:3]) / 255.0), rgba[3] / 255.0]))
        faces += len(mesh.faces)
    return faces


def _add_collisions(link: ET.Element, pieces, out: pathlib.Path, stem: str, arm: str, *, write: bool) -> None:
    """Write the convex pieces as ``collision/<stem>_<k>.obj`` (unless kept) and add them to ``link``."""
    for k, piece in enumerate(pieces):
        file = out / "collision" / f"{stem}_{k}.obj"
        if write:
            piece.export(str(file), file_type="obj", include_normals=False)
        collision = _sub(link, "collision", name=f"{stem}_collision_{k}")
        mesh = _sub(_sub(collision, "geometry"), "mesh",
                    filename=f"package://fml_drake_models/meshes/{arm}/collision/{file.name}")
        _sub(mesh, "drake:declare_convex")


def _take_meshes(link: ET.Element, tag: str):
    """Remove ``link``'s ``tag`` elements (visual, collision) that hold a mesh: ``(k, filename, X)`` each."""
    for k, element in enumerate(link.findall(tag)):
        mesh = element.find("geometry/mesh")
        if mesh is not None:
            link.remove(element)
            yield k, mesh.get("filename"), _origin(element)


def _fresh(out: pathlib.Path, reuse_collision: bool) -> None:
    for sub in ("visual", "collision"):
        (out / sub).mkdir(parents=True, exist_ok=True)
        if sub == "visual" or not reuse_collision:
            for old in (out / sub).glob("*.obj"):
                old.unlink()


def _write_urdf(robot: ET.Element, path: pathlib.Path, what: str) -> None:
    robot.set("xmlns:drake", "http://drake.mit.edu")
    tree = ET.ElementTree(robot)
    ET.indent(tree, space="  ")
    note = textwrap.fill(f"{what}: GENERATED by models/tools/make_arm_models.py; see meshes/{path.stem}/SOURCE.md.",
                         width=96, initial_indent="  ", subsequent_indent="  ")
    header = f"<?xml version=\"1.0\"?>\n<!--\n{note}\n-->\n"
    path.write_text(header + ET.tostring(robot, encoding="unicode") + "\n", encoding="utf-8")
    print(f"wrote {path}")


def make_ur3(args, robots: pathlib.Path) -> None:
    source = robots / "ur_description"
    ours = ET.parse(MODELS / "ur3_cylinders.urdf")
    ros = ET.parse(source / "urdf" / "ur3_robot.urdf").getroot()
    offsets = frame_offsets(ours.getroot(), ros)
    out = MODELS / "meshes" / "ur3"
    _fresh(out, args.reuse_collision)
    robot = ours.getroot()
    # the next joint's origin is DH frame i in our link frame i (for wrist 3: the flange)
    next_joint = {j.find("parent").get("link"): j for j in robot.findall("joint")
                  if j.find("parent").get("link") in LINKS and j.find("child").get("link") not in ("tool_tip",)}
    for index, link_name in enumerate(LINKS):
        link = next(l for l in robot.findall("link") if l.get("name") == link_name)
        for child in list(link):  # the tool pointer on the flange is ours, not the arm's: it stays
            if not (child.get("name") or "").startswith("tool_"):
                link.remove(child)
        name = MESH_NAMES[link_name]
        if args.reuse_collision:
            pieces, how = _kept_pieces(out / "collision", name)
        else:
            pieces, how = _convex_pieces(source / "meshes" / "ur3" / "collision" / f"{name}.stl",
                                         offsets[link_name], args.seed + index)
        mass = BASE_MASS if index == 0 else UR_MASSES[index - 1]
        if index == 0:
            com = sum(p.volume * p.center_mass for p in pieces) / sum(p.volume for p in pieces)
        else:
            com = (_origin(next_joint[link_name]) @ np.r_[UR_COMS_DH[index - 1], 1.0])[:3]
        I = _inertia(pieces, mass)
        inertial = _sub(link, "inertial")
        _sub(inertial, "origin", xyz=_vec(com), rpy="0 0 0")
        _sub(inertial, "mass", value=f"{mass:g}")
        _sub(inertial, "inertia", ixx=f"{I[0, 0]:.9g}", ixy=f"{I[0, 1]:.9g}", ixz=f"{I[0, 2]:.9g}",
             iyy=f"{I[1, 1]:.9g}", iyz=f"{I[1, 2]:.9g}", izz=f"{I[2, 2]:.9g}")
        groups = _visual_groups(source / "meshes" / "ur3" / "visual" / f"{name}.dae", offsets[link_name])
        faces = _add_visuals(link, groups, out, name, "ur3")
        _add_collisions(link, pieces, out, name, "ur3", write=not args.reuse_collision)
        print(f"{link_name}: {faces} visual faces, collision {how}, {mass:g} kg at {np.round(com, 4).tolist()} m")
    robot.set("name", "ur3")
    _write_urdf(robot, MODELS / "ur3.urdf", "The UR3 with the manufacturer's meshes on the kinematics, limits, tool frames "
                "and transmissions of ur3_cylinders.urdf (the UR3 DH table: edit that, then regenerate)")
    _write_source_note(out, arm="UR3's", upstream="ros-industrial's `ur_description` (the `universal_robot` "
                       "repository, licence BSD)", folder="ur_description/meshes/ur3",
                       frames="the DH link frames of `ur3_cylinders.urdf`")


UPSTREAM = {
    "ur5": dict(urdf="ur_description/urdf/ur5_robot.urdf", name="ur5", title="UR5", folder="ur_description/meshes/ur5",
                upstream="ros-industrial's `ur_description` (the `universal_robot` repository, licence BSD)",
                weld=(), pointer="tool0", what="The UR5 with the manufacturer's meshes (ros-industrial's URDF)"),
    "panda": dict(urdf="panda_description/urdf/panda.urdf", name="panda", title="Panda", folder="panda_description/meshes",
                  upstream="Franka Emika's `franka_description` (licence Apache-2.0: `LICENSE` beside this file)",
                  licence="panda_description/LICENSE",
                  weld=("panda_finger_joint1", "panda_finger_joint2"), pointer=None,
                  what="The Franka Panda with the manufacturer's meshes, fingers welded shut (Franka's URDF)"),
}


def _local(robots: pathlib.Path, url: str) -> pathlib.Path:
    return robots / url.split("/robots/", 1)[1]


def make_upstream(arm: str, args, robots: pathlib.Path) -> None:
    spec = UPSTREAM[arm]
    robot = ET.parse(robots / spec["urdf"]).getroot()
    for gazebo in robot.findall("gazebo"):
        robot.remove(gazebo)
    for joint in robot.findall("joint"):  # the scenario welds the base where the arm stands
        if joint.find("parent").get("link") == "world":
            robot.remove(joint)
    for link in robot.findall("link"):
        if link.get("name") == "world":
            robot.remove(link)
    out = MODELS / "meshes" / arm
    _fresh(out, args.reuse_collision)
    for index, link in enumerate(robot.findall("link")):
        name = link.get("name")
        for k, filename, X in list(_take_meshes(link, "visual")):
            _add_visuals(link, _visual_groups(_local(robots, filename), X), out, f"{name}_{k}", arm)
        for k, filename, X in list(_take_meshes(link, "collision")):
            stem = f"{name}_{k}"
            if args.reuse_collision:
                pieces, how = _kept_pieces(out / "collision", stem)
            else:
                pieces, how = _convex_pieces(_local(robots, filename), X, args.seed + index)
            _add_collisions(link, pieces, out, stem, arm, write=not args.reuse_collision)
            print(f"{name}: collision {how}")
        if name == spec["pointer"]:  # a 4 cm tool pointer on the flange, as the UR3 has
            for role in ("visual", "collision"):
                element = _sub(link, role, name=f"tool_pointer_{role}")
                _sub(element, "origin", xyz="0 0 0.018", rpy="0 0 0")
                _sub(_sub(element, "geometry"), "cylinder", radius="0.012", length="0.036")
                if role == "visual":
                    _sub(_sub(element, "material"), "color", rgba="0.95 0.55 0.15 1")
    for joint in robot.findall("joint"):
        for unsupported in joint.findall("safety_controller"):  # Drake ignores it, and says so
            joint.remove(unsupported)
        if joint.get("name") in spec["weld"]:
            joint.set("type", "fixed")
            for tag in ("axis", "limit", "dynamics", "mimic"):
                for child in joint.findall(tag):
                    joint.remove(child)
    driven = {t.find("joint").get("name") for t in robot.findall("transmission") if t.find("joint") is not None}
    for joint in robot.findall("joint"):
        if joint.get("type") in ("revolute", "continuous") and joint.get("name") not in driven:
            transmission = _sub(robot, "transmission", name=f"{joint.get('name')}_transmission")
            _sub(transmission, "type").text = "transmission_interface/SimpleTransmission"
            _sub(transmission, "joint", name=joint.get("name"))
            _sub(_sub(transmission, "actuator", name=f"{joint.get('name')}_motor"), "mechanicalReduction").text = "1"
    robot.set("name", spec["name"])
    _write_urdf(robot, MODELS / f"{arm}.urdf", spec["what"])
    _write_source_note(out, arm=f"{spec['title']}'s", upstream=spec["upstream"], folder=spec["folder"],
                       frames="the upstream URDF's link frames")
    if "licence" in spec:  # the upstream's own licence travels with its meshes
        (out / "LICENSE").write_text((robots / spec["licence"]).read_text(encoding="utf-8"), encoding="utf-8")


def make_perception_meshes(arm: str) -> None:
    """``meshes/<arm>/perception/<name>.obj``: each visual mesh decimated to
    :data:`PERCEPTION_RATIO` of its faces (the station's cameras render these in its place)."""
    import trimesh  # lazy: only the converter needs it

    visual, out = MODELS / "meshes" / arm / "visual", MODELS / "meshes" / arm / "perception"
    out.mkdir(exist_ok=True)
    total = kept = 0
    for path in sorted(visual.glob("*.obj")):
        mesh = trimesh.load(path, force="mesh", process=False)
        faces = max(PERCEPTION_MIN_FACES, int(len(mesh.faces) * PERCEPTION_RATIO))
        if len(mesh.faces) > faces:
            mesh = mesh.simplify_quadric_decimation(face_count=faces)
        mesh.export(out / path.name, include_normals=True, include_texture=False)
        total, kept = total + len(trimesh.load(path, force="mesh", process=False).faces), kept + len(mesh.faces)
    print(f"{arm}: perception meshes {kept} faces (visual {total})")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("arm", choices=("ur3", "ur5", "panda", "all"), help="which arm to regenerate")
    parser.add_argument("--perception-only", action="store_true",
                        help="only remake meshes/<arm>/perception from the shipped visual meshes (needs trimesh "
                             "and fast-simplification alone)")
    parser.add_argument("--seed", type=int, default=0, help="CoACD's seed")
    parser.add_argument("--reuse-collision", action="store_true",
                        help="keep the collision pieces already in meshes/<arm>/collision (skips CoACD, minutes)")
    args = parser.parse_args(argv)
    arms = ("ur3", "ur5", "panda") if args.arm == "all" else (args.arm,)
    robots = None if args.perception_only else _robots_root()
    for arm in arms:
        if not args.perception_only:
            make_ur3(args, robots) if arm == "ur3" else make_upstream(arm, args, robots)
        make_perception_meshes(arm)
    return 0


if __name__ == "__main__":
    sys.exit(main())
