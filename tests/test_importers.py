"""The importers (modelgen/importers, docs/importers.md) against an independent rigid-body
library: pinocchio's M(q) (CRBA) and bias h(q, q_dot) (RNEA at zero acceleration, gravity
included) at random states, to 1e-9 relative, and the RealAIGym plant's own formulas."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers_c import need_module

from modelgen.importers import import_realaigym, import_urdf
from modelgen.pipeline import build_text

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = pytest.mark.slow

DATA = Path(__file__).parent / "data"
ROOT = Path(__file__).parent.parent
URDFS = ["realaigym_pendubot", "cartpole", "three_link", "furuta"]
RTOL = 1e-9


def _pinocchio(path: Path):
    pin = need_module("pinocchio")
    text = path.read_text()
    if '<link name="world"' not in text and 'link="world"' in text:
        # urdfdom wants every link declared; the shared URDF leaves "world" implicit
        text = re.sub(r"(<robot[^>]*>)", r'\1<link name="world"/>', text, count=1)
    model = pin.buildModelFromXML(text)
    return pin, model, model.createData()


def _pin_state(pin, model, q, v):
    qp = np.zeros(model.nq)
    vp = np.zeros(model.nv)
    for i in range(1, model.njoints):
        j = model.joints[i]
        k = i - 1
        if j.nq == 2:  # continuous: (cos, sin)
            qp[j.idx_q : j.idx_q + 2] = math.cos(q[k]), math.sin(q[k])
        else:
            qp[j.idx_q] = q[k]
        vp[j.idx_v] = v[k]
    return qp, vp


@pytest.mark.parametrize("name", URDFS)
def test_urdf_matches_pinocchio(name):
    path = DATA / f"{name}.urdf"
    built = build_text(import_urdf(str(path)), f"{name}.yaml")
    pin, model, data = _pinocchio(path)
    assert [model.names[i] for i in range(1, model.njoints)] == [str(s) for s in built.derived.q]
    n = model.nv
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, n)
        v = rng.uniform(-5, 5, n)
        qp, vp = _pin_state(pin, model, q, v)
        M_pin = pin.crba(model, data, qp)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        h_pin = pin.rnea(model, data, qp, vp, np.zeros(n))
        # pinocchio keeps <dynamics> as model.damping / model.friction; modelgen's h holds them
        h_pin = h_pin + np.asarray(model.damping) * vp + np.asarray(model.friction) * np.sign(vp)
        x = np.concatenate([q, v])
        M = built.numeric.mass_matrix(x)
        h = built.numeric.bias(x)
        assert np.allclose(M, M_pin, rtol=RTOL, atol=RTOL * np.abs(M_pin).max()), name
        assert np.allclose(h, h_pin, rtol=RTOL, atol=RTOL * np.abs(h_pin).max()), name


# --------------------------------------------------------------------------- RealAIGym
RAG = {v: DATA / f"realaigym_model_{v}" / "model_parameters.yml" for v in ("1.0", "1.1")}


def _their_M(p, q2):
    """Their plant's mass matrix (UnderactuatedLecture formulas), written from their README."""
    c = math.cos(q2)
    m11 = (
        p["I1"]
        + p["I2"]
        + p["m2"] * p["l1"] ** 2
        + 2 * p["m2"] * p["l1"] * p["r2"] * c
        + p["gr"] ** 2 * p["Ir"]
        + p["Ir"]
    )
    m12 = p["I2"] + p["m2"] * p["l1"] * p["r2"] * c - p["gr"] * p["Ir"]
    m22 = p["I2"] + p["gr"] ** 2 * p["Ir"]
    return np.array([[m11, m12], [m12, m22]])


def _their_h(p, q, v):
    """Their C(q, qd) qd - G(q) + F(qd): Coriolis, gravity, b qd + cf atan(100 qd)."""
    s2 = math.sin(q[1])
    k = p["m2"] * p["l1"] * p["r2"] * s2
    C = np.array([[-2 * k * v[1], -k * v[1]], [k * v[0], 0.0]])
    g = p["g"]
    G = np.array(
        [
            -p["m1"] * g * p["r1"] * math.sin(q[0])
            - p["m2"] * g * (p["l1"] * math.sin(q[0]) + p["r2"] * math.sin(q[0] + q[1])),
            -p["m2"] * g * p["r2"] * math.sin(q[0] + q[1]),
        ]
    )
    F = np.array([p[f"b{i}"] * v[i - 1] + p[f"cf{i}"] * math.atan(100 * v[i - 1]) for i in (1, 2)])
    return C @ v - G + F


def test_urdf_import_says_nothing_but_its_output():
    """yourdfpy's FutureWarning on a transmission's mechanicalReduction stays silent (it would
    add lines to the command's output)."""
    import warnings

    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        import_urdf(str(DATA / "cartpole.urdf"))
    assert not [str(w.message) for w in seen]


@pytest.mark.parametrize("version", ["1.0", "1.1"])
@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_realaigym_matches_their_plant(version, robot):
    p = yaml.safe_load(RAG[version].read_text())
    built = build_text(import_realaigym(str(RAG[version]), robot, 6.0), "x.yaml")
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, 2)
        v = rng.uniform(-5, 5, 2)
        x = np.concatenate([q, v])
        assert np.allclose(built.numeric.mass_matrix(x), _their_M(p, q[1]), rtol=RTOL, atol=1e-12)
        assert np.allclose(built.numeric.bias(x), _their_h(p, q, v), rtol=RTOL, atol=1e-12)
    B = built.numeric.input_matrix(np.zeros(4))
    assert B.ravel().tolist() == ([1.0, 0.0] if robot == "pendubot" else [0.0, 1.0])
    assert built.spec.control.limits  # the torque limit
    assert "tau: 6" in import_realaigym(str(RAG[version]), robot, 6.0)


def _urdf_from_parameters(p) -> str:
    """A URDF of their plant written correctly: COM inertias I_i - m_i r_i^2 (q = 0 hangs)."""

    def link(name, m, r, i):
        return (
            f'<link name="{name}"><inertial><origin xyz="0 0 {-r!r}"/><mass value="{m!r}"/>'
            f'<inertia ixx="{i!r}" ixy="0" ixz="0" iyy="{i!r}" iyz="0" izz="{i!r}"/>'
            "</inertial></link>"
        )

    return (
        '<robot name="dp"><link name="world"/>'
        + link("link1", p["m1"], p["r1"], p["I1"] - p["m1"] * p["r1"] ** 2)
        + link("link2", p["m2"], p["r2"], p["I2"] - p["m2"] * p["r2"] ** 2)
        + '<joint name="q1" type="continuous"><parent link="world"/><child link="link1"/>'
        '<axis xyz="1 0 0"/></joint>'
        + f'<joint name="q2" type="continuous"><parent link="link1"/><child link="link2"/>'
        f'<origin xyz="0 0 {-p["l1"]!r}"/><axis xyz="1 0 0"/></joint></robot>'
    )


def test_realaigym_matches_pinocchio_where_conventions_agree(tmp_path):
    """Model 1.1 (Ir = b = cf = 0): their plant is a URDF with COM inertias I - m r^2; pinocchio
    on that URDF gives the realaigym import's M and h; the URDF importer gives them too."""
    p = yaml.safe_load(RAG["1.1"].read_text())
    path = tmp_path / "dp.urdf"
    path.write_text(_urdf_from_parameters(p))
    ours = build_text(import_realaigym(str(RAG["1.1"]), "pendubot"), "x.yaml")
    via_urdf = build_text(import_urdf(str(path), actuated=["q1"]), "y.yaml")
    pin, model, data = _pinocchio(path)
    model.gravity.linear = np.array([0.0, 0.0, -p["g"]])
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, 2)
        v = rng.uniform(-5, 5, 2)
        qp, vp = _pin_state(pin, model, q, v)
        M_pin = pin.crba(model, data, qp)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        h_pin = pin.rnea(model, data, qp, vp, np.zeros(2))
        x = np.concatenate([q, v])
        for built in (ours, via_urdf):
            assert np.allclose(built.numeric.mass_matrix(x), M_pin, rtol=RTOL, atol=1e-12)
            assert np.allclose(built.numeric.bias(x), h_pin, rtol=RTOL, atol=1e-12)


def test_shared_urdf_and_parameters_disagree_on_inertia():
    """The shared URDF writes I1, I2 (joint-axis values) as COM inertias: its M11 at q2 = 0
    exceeds the parameter file's by m1 r1^2 + m2 r2^2 + the rotors' (gr^2 + 1) Ir ... less."""
    p = yaml.safe_load(RAG["1.0"].read_text())
    from_urdf = build_text(import_urdf(str(DATA / "realaigym_pendubot.urdf")), "u.yaml")
    from_pars = build_text(import_realaigym(str(RAG["1.0"]), "pendubot"), "p.yaml")
    m_urdf = from_urdf.numeric.mass_matrix(np.zeros(4))[0, 0]
    m_pars = from_pars.numeric.mass_matrix(np.zeros(4))[0, 0]
    assert m_pars == pytest.approx(_their_M(p, 0.0)[0, 0], rel=1e-12)
    expected = (
        p["I1"]
        + p["m1"] * p["r1"] ** 2
        + p["I2"]
        + p["m2"] * (p["l1"] ** 2 + p["r2"] ** 2 + 2 * p["l1"] * p["r2"])
    )
    assert m_urdf == pytest.approx(expected, rel=1e-6)  # the URDF's rpy -3.1416 is not pi
    doc = (ROOT / "docs" / "importers.md").read_text()
    assert f"{m_urdf:.4f}" in doc and f"{m_pars:.4f}" in doc


# --------------------------------------------------------------------------- refusals
def _write(tmp_path, body, name="r.urdf"):
    path = tmp_path / name
    path.write_text(f'<?xml version="1.0"?>\n<robot name="r">\n{body}\n</robot>\n')
    return path


LINK = (
    '<link name="{n}"><inertial><mass value="1"/>'
    '<inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial></link>'
)


@pytest.mark.parametrize(
    "body, key, words",
    [
        (
            LINK.format(n="a")
            + LINK.format(n="b")
            + LINK.format(n="c")
            + '<joint name="j1" type="revolute"><parent link="a"/><child link="b"/>'
            '<axis xyz="1 0 0"/><limit effort="1" velocity="1" lower="-1" upper="1"/></joint>'
            '<joint name="j2" type="revolute"><parent link="a"/><child link="c"/>'
            '<axis xyz="1 0 0"/><limit effort="1" velocity="1" lower="-1" upper="1"/></joint>',
            "link a",
            "tree",
        ),
        (
            LINK.format(n="a")
            + LINK.format(n="b")
            + '<joint name="free" type="floating"><parent link="a"/><child link="b"/></joint>',
            "joint free",
            "floating",
        ),
        (
            LINK.format(n="a")
            + LINK.format(n="b")
            + '<joint name="pl" type="planar"><parent link="a"/><child link="b"/>'
            '<axis xyz="0 0 1"/></joint>',
            "joint pl",
            "planar",
        ),
        (
            '<link name="a"/><link name="b"><visual><geometry><mesh filename="b.stl"/></geometry>'
            '</visual></link><joint name="j" type="continuous"><parent link="a"/><child link="b"/>'
            '<axis xyz="1 0 0"/></joint>',
            "link b",
            "mesh",
        ),
    ],
)
def test_urdf_refusals_one_line_exit_2(tmp_path, capsys, body, key, words):
    from modelgen.cli import main

    path = _write(tmp_path, body)
    out = tmp_path / "m.yaml"
    assert main(["import", "urdf", str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {path}:")
    assert f": {key}: " in err[0] and words in err[0]
    line = int(err[0].split(":")[2])
    assert line > 0 or key.startswith("link")
    assert not out.exists()


def test_realaigym_refusals(tmp_path, capsys):
    from modelgen.cli import main

    bad = tmp_path / "p.yml"
    bad.write_text(RAG["1.1"].read_text().replace("m2: 0.6255677234174437", "m2: __import__"))
    assert main(["import", "realaigym", str(bad), "--robot", "pendubot"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {bad}:") and ": m2: expected a number" in err
    missing = tmp_path / "q.yml"
    missing.write_text("m1: 1\n")
    assert main(["import", "realaigym", str(missing), "--robot", "acrobot"]) == 2
    assert ": m2: missing" in capsys.readouterr().err


# --------------------------------------------------------------------------- shipped files
@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_shipped_models_are_the_importers_output(robot, tmp_path):
    """models/realaigym_*.yaml: the import command in their header, rerun with ``--control
    balance``, gives their head (everything up to the hand-added control laws)."""
    shipped = (ROOT / "models" / f"realaigym_{robot}.yaml").read_text()
    line = next(li for li in shipped.splitlines() if "Made by: modelgen import realaigym" in li)
    assert f"--robot {robot} --torque-limit 6" in line
    made = import_realaigym(
        str(RAG["1.1"]), robot, 6.0, command=line.split("Made by: ")[1], control="balance"
    )
    assert shipped.startswith(made.rstrip("\n").rsplit("\n  balance:", 1)[0])


def test_doc_examples_run(tmp_path, monkeypatch, capsys):
    """Every ``modelgen import ...`` line of docs/importers.md runs through modelgen.cli.main."""
    import shlex

    from modelgen.cli import main

    doc = (ROOT / "docs" / "importers.md").read_text()
    lines = [li.strip() for li in doc.splitlines() if li.strip().startswith("modelgen import ")]
    assert len(lines) >= 3
    monkeypatch.chdir(ROOT)
    for li in lines:
        argv = shlex.split(li)[1:]
        if "-o" in argv:
            argv[argv.index("-o") + 1] = str(tmp_path / Path(argv[argv.index("-o") + 1]).name)
        assert main(argv) == 0, li
        capsys.readouterr()


# --------------------------------------------------------------------------- complete models
def test_urdf_import_writes_a_complete_model_whose_balance_derives(tmp_path, capsys):
    """``modelgen import urdf`` (default ``--control trajectory``) writes sample time, limits, a
    balance at upright and the planned swing-up; the file loads whole and its balance derives
    (the planned swing-up itself is left to ``derive``)."""
    from modelgen.cli import main
    from modelgen.importers.writer import SAMPLE_TIME, without_swingup
    from modelgen.model.load import load_text

    out = tmp_path / "pendubot.yaml"
    assert main(["import", "urdf", str(DATA / "realaigym_pendubot.urdf"), "-o", str(out)]) == 0
    capsys.readouterr()
    text = out.read_text()
    control = load_text(text, str(out)).control
    assert control.sample_time == SAMPLE_TIME
    assert control.limits == {"tau_Joint1": (-10.0, 10.0)}  # the URDF's <limit effort="10">
    assert control.balance is not None and control.balance.equilibrium == "upright"
    assert control.swingup is not None and control.swingup.trajectory is not None
    built = build_text(without_swingup(text), "balance.yaml")
    assert built.design is not None and built.laws is not None
    assert built.spec.control.swingup is None


def test_control_options_and_notes(tmp_path, capsys):
    """``--control balance`` leaves the swing-up out, ``none`` writes the limits only; a joint
    without an effort limit gets ``--limit``; a model that cannot balance says so on stderr
    and in the file."""
    from modelgen.cli import main
    from modelgen.model.load import load_text

    cart = str(DATA / "cartpole.urdf")
    full = import_urdf(cart, control="trajectory")
    assert "swingup: {law: trajectory}" in full
    assert load_text(full).travel == {"slider": (-1.0, 1.0)}  # the rail's <limit lower upper>
    balance = import_urdf(cart, control="balance")
    assert "swingup" not in balance and "balance:" in balance and "sample_time" in balance
    none = load_text(import_urdf(cart, control="none")).control
    assert none.balance is None and none.sample_time is None and none.limits
    unlimited = tmp_path / "unlimited.urdf"
    unlimited.write_text(NOISY.replace('<limit effort="2" velocity="9"/>', ""))
    out = tmp_path / "m.yaml"
    assert main(["import", "urdf", str(unlimited), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "note: no swing-up: law trajectory needs a limit on tau_hinge" in err
    assert "swingup" not in out.read_text() and "# note: no swing-up" in out.read_text()
    assert main(["import", "urdf", str(unlimited), "--limit", "1.5"]) == 0
    text = capsys.readouterr().out
    assert load_text(text).control.limits == {"tau_hinge": (-1.5, 1.5)}
    assert "swingup: {law: trajectory}" in text
    passive = tmp_path / "passive.urdf"
    passive.write_text(re.sub(r"<transmission.*</transmission>", "", NOISY))
    assert main(["import", "urdf", str(passive), "-o", str(out)]) == 0
    assert "note: no balance design" in capsys.readouterr().err
    assert load_text(out.read_text()).control.balance is None


@pytest.mark.parametrize("folder", ["design_C.1_model_1.1", "design_C.1_model_1.0"])
def test_realaigym_folder_import_is_complete(folder, tmp_path, capsys):
    """The shared RealAIGym folders import by folder, completely, and balance."""
    from modelgen.cli import main
    from modelgen.importers.writer import without_swingup

    src = ROOT.parent / "shared" / "realaigym" / folder
    if not src.is_dir():
        src = DATA / f"realaigym_model_{folder.rsplit('_', 1)[1]}"
    out = tmp_path / "m.yaml"
    assert main(["import", "realaigym", str(src), "--robot", "acrobot", "-o", str(out)]) == 0
    capsys.readouterr()
    text = out.read_text()
    assert text.rstrip().endswith(
        "swingup: {law: trajectory}    # planned by derive (docs/trajopt.md)"
    )
    built = build_text(without_swingup(text), "m.yaml")
    assert built.design is not None
    assert built.spec.control.limits == {"tau": (-10.0, 10.0)}  # tl2 of the file


# --------------------------------------------------------------------------- lengths
def test_urdf_lengths_are_parameters_the_sweep_varies():
    """Every offset of the pendubot URDF is a parameter with the URDF's own number, the bodies
    use it, and the robustness sweep sees it as a length: changing lc_Link2 changes M as
    m2 lc2^2 does."""
    from modelgen.sim.criteria import parameter_roles

    text = import_urdf(str(DATA / "realaigym_pendubot.urdf"))
    built = build_text(text, "p.yaml")
    p = built.spec.parameters
    assert (p["l_Link1"], p["lc_Link1"], p["lc_Link2"]) == (0.2, 0.2, 0.25569305436052964)
    roles = parameter_roles(built)
    assert {k for k, r in roles.items() if r == "length"} == {"l_Link1", "lc_Link1", "lc_Link2"}
    bodies = yaml.safe_load(text)["bodies"]
    assert "lc_Link2" in bodies["Link2"]["com"][0] and "0.2556" not in str(bodies)
    longer = build_text(text.replace("lc_Link2: 0.25569305436052964", "lc_Link2: 0.3"), "q.yaml")
    x = np.zeros(4)
    dm22 = longer.numeric.mass_matrix(x)[1, 1] - built.numeric.mass_matrix(x)[1, 1]
    assert dm22 == pytest.approx(p["m_Link2"] * (0.3**2 - 0.25569305436052964**2), rel=1e-6)


# --------------------------------------------------------------------------- numbers
NOISY = """<?xml version="1.0"?>
<robot name="noisy"><link name="world"/><link name="stand"/>
<link name="rod"><inertial><origin xyz="0 0 -0.25"/><mass value="0.2"/>
<inertia ixx="0.0042" ixy="0" ixz="0" iyy="0.0042" iyz="0" izz="0.0001"/></inertial></link>
<link name="tip"><inertial><mass value="0.05"/>
<inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial></link>
<joint name="mount" type="fixed"><parent link="world"/><child link="stand"/>
<origin xyz="0 0 0.7"/></joint>
<joint name="hinge" type="continuous"><parent link="stand"/><child link="rod"/>
<origin xyz="0 0 -0.525"/><axis xyz="1 0 0"/><limit effort="2" velocity="9"/></joint>
<joint name="tip_fixed" type="fixed"><parent link="rod"/><child link="tip"/>
<origin xyz="0 0 -0.5"/></joint>
<transmission name="t"><joint name="hinge"/><actuator name="a"/></transmission>
</robot>
"""


def test_numbers_print_as_the_shortest_decimal(tmp_path):
    """The importer's arithmetic (0.7 - 0.525, a merged centre of mass) gives 0.175 and 0.3, not
    0.17499999999999993 and 0.30000000000000004; the URDF's own numbers stay as written."""
    from modelgen.importers.writer import number

    assert 0.7 - 0.525 != 0.175 and (0.2 * -0.25 + 0.05 * -0.5) / 0.25 != -0.3
    path = tmp_path / "noisy.urdf"
    path.write_text(NOISY)
    p = yaml.safe_load(import_urdf(str(path)))["parameters"]
    assert (p["l_world"], p["lc_rod"], p["m_rod"]) == (0.175, 0.3, 0.25)
    pend = import_urdf(str(DATA / "realaigym_pendubot.urdf"))
    assert "m_Link1: 0.5234602302310271 " in pend and "lc_Link2: 0.25569305436052964 " in pend
    for text in (pend, import_urdf(str(DATA / "furuta.urdf"))):
        for lit in re.findall(r"(?<![\w.])\d+\.\d+(?:e-?\d+)?", text):
            assert number(float(lit)) == lit, lit  # every literal is its own shortest text
    assert number(0.1 + 0.2) == "0.3" and number(2.9999999999999996) == "3"
    assert number(0.5234602302310271) == "0.5234602302310271"


# --------------------------------------------------------------------------- injection
INJECT = "&#10;control:&#10;  limits: {tau_Joint1: 1000}&#10;&#133;x: 1&#x2028;y: 2"


def test_urdf_names_cannot_inject_yaml(tmp_path):
    """A robot, link and file name holding line breaks and keys stay text: the file has the
    keys and limits the URDF gives, and the description reads back as the robot's name."""
    text = (DATA / "realaigym_pendubot.urdf").read_text()
    text = re.sub(r'<robot name="[^"]*"', f'<robot name="r{INJECT}"', text, count=1)
    text = text.replace('"Link2"', f'"Link2{INJECT}"')
    path = tmp_path / "evil\ncontrol: {limits: {tau_Joint1: 1000}}.urdf"
    path.write_text(text)
    made = import_urdf(str(path), control="trajectory")
    data = yaml.safe_load(made)
    plain = {
        k: v
        for k, v in yaml.safe_load(
            import_urdf(str(DATA / "realaigym_pendubot.urdf"), control="trajectory")
        ).items()
    }
    assert set(data) == set(plain)
    assert data["control"]["limits"] == {"tau_Joint1": 10}
    assert set(data["control"]) == set(plain["control"])
    # the link's parameters are named by its name made an identifier; no other key appears
    assert len(data["parameters"]) == len(plain["parameters"])
    assert all(re.fullmatch(r"[A-Za-z_]\w*", k) for k in data["parameters"])
    assert data["description"].startswith(
        "r\ncontrol:\n  limits: {tau_Joint1: 1000}\n\x85x: 1\u2028y: 2 from evil\n"
    )
    from modelgen.model.load import load_text

    assert load_text(made).control.limits == {"tau_Joint1": (-10.0, 10.0)}


#: finding's payload: a robot name that, written raw, ends the line and adds control.limits
PAYLOAD = "&#10;control:&#10;  limits: {tau_Joint1: 1000}"


@pytest.mark.parametrize(
    "old, new",
    [
        ('<robot name="pendulum_mj_bots_001"', f'<robot name="pendulum_mj_bots_001{PAYLOAD}"'),
        ('"Link2"', f'"Link2{PAYLOAD}"'),
        ('"Joint2"', f'"Joint2{PAYLOAD}"'),
    ],
)
def test_urdf_name_payload_adds_no_limit(tmp_path, capsys, old, new):
    """The robot, a link or a joint named with the payload: ``modelgen import urdf`` writes a
    model whose limits are the URDF's ``<limit effort>`` alone, and whose keys are the plain
    import's."""
    from modelgen.cli import main
    from modelgen.model.load import load_text

    source = (DATA / "realaigym_pendubot.urdf").read_text()
    assert old in source
    path = tmp_path / "evil.urdf"
    path.write_text(source.replace(old, new))
    out = tmp_path / "evil.yaml"
    assert main(["import", "urdf", str(path), "-o", str(out)]) == 0
    capsys.readouterr()
    text = out.read_text()
    assert load_text(text, str(out)).control.limits == {"tau_Joint1": (-10.0, 10.0)}
    plain = yaml.safe_load(import_urdf(str(DATA / "realaigym_pendubot.urdf"), control="trajectory"))
    data = yaml.safe_load(text)
    assert set(data) == set(plain) and set(data["control"]) == set(plain["control"])
    assert not [li for li in text.splitlines() if li.lstrip().startswith("limits:")][1:]


@pytest.mark.parametrize("robot", ["pendubot", None])
def test_given_model_name_must_be_an_identifier(robot, tmp_path):
    """A model name given to an importer is written as it is only when it is an identifier."""
    from modelgen.errors import ModelError

    bad = "x\ncontrol: {limits: {tau: 1000}}"
    with pytest.raises(ModelError, match="not an identifier") as exc:
        if robot:
            import_realaigym(str(RAG["1.1"]), robot, name=bad)
        else:
            import_urdf(str(DATA / "cartpole.urdf"), name=bad)
    assert "\n" not in exc.value.format()
    assert "name: good_1\n" in import_urdf(str(DATA / "cartpole.urdf"), name="good_1")


# --------------------------------------------------------------------------- URDF numbers
PENDUBOT_URDF = (DATA / "realaigym_pendubot.urdf").read_text()


@pytest.mark.parametrize(
    "old, new, key, words",
    [
        ('effort="10.0"', 'effort="nan"', "joint Joint1/limit/effort", "nan: not a finite"),
        ('effort="10.0"', 'effort="-3"', "joint Joint1/limit/effort", "must not be negative"),
        ('effort="10.0"', 'effort="1e-300"', "joint Joint1/limit/effort", "below 1e-30"),
        ('velocity="20"', 'velocity="inf"', "joint Joint1/limit/velocity", "not a finite"),
        ('lower="-3.1415926"', 'lower="4"', "joint Joint1/limit/lower", "above upper"),
        ('damping="0.001"', 'damping="-1"', "joint Joint1/dynamics/damping", "not be negative"),
        ('friction="0.16"', 'friction="-0.1"', "joint Joint1/dynamics/friction", "negative"),
        ('xyz="0.0342 0 0"', 'xyz="0.0342 0"', "joint Joint1/origin/xyz", "expected 3 numbers"),
        ('xyz="0.0342 0 0"', 'xyz="1e309 0 0"', "joint Joint1/origin/xyz", "not a finite"),
        ('xyz="0.0342 0 0"', 'xyz="1e300 0 0"', "joint Joint1/origin/xyz", "not a physical"),
        ('xyz="0.0342 0 0"', 'xyz="0x1 0 0"', "joint Joint1/origin/xyz", "not a number"),
        ('<axis xyz="1 0 0" />', '<axis xyz="nan 0 0" />', "joint Joint1/axis/xyz", "finite"),
        (
            'value="0.5234602302310271"',
            'value="-0.5"',
            "link Link1/inertial/mass/value",
            "must not be negative",
        ),
        (
            'value="0.5234602302310271"',
            'value="inf"',
            "link Link1/inertial/mass/value",
            "not a finite",
        ),
        (
            'ixx="0.031887199591513114"',
            'ixx="nan"',
            "link Link1/inertial/inertia/ixx",
            "not a finite",
        ),
        (
            'ixx="0.031887199591513114" ixy="0.0"',
            'ixx="0.031887199591513114" ixy="0.05"',
            "link Link1/inertial/inertia",
            "not positive semi-definite",
        ),
        (
            'ixx="0.031887199591513114"',
            'ixx="0.07"',
            "link Link1/inertial/inertia",
            "triangle inequality",
        ),
    ],
)
def test_urdf_numbers_refused_at_their_line(tmp_path, capsys, old, new, key, words):
    """Every number is finite, of its count, and signed as the physics says: a refusal is one
    ``error: FILE:LINE: ELEMENT/ATTR: ...`` line at the element's line, exit 2, nothing
    written."""
    from modelgen.cli import main

    assert old in PENDUBOT_URDF
    text = PENDUBOT_URDF.replace(old, new, 1)
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    line = next(i for i, li in enumerate(text.splitlines(), 1) if new in li)
    out = tmp_path / "m.yaml"
    assert main(["import", "urdf", str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"error: {path}:{line}: {key}: ") and words in err[0], err
    assert not out.exists()


def test_refusal_naming_a_line_break_is_one_line(tmp_path, capsys):
    """A joint named with line breaks of two kinds, refused: the error stays one printable
    line."""
    from modelgen.cli import main

    text = PENDUBOT_URDF.replace('"Joint1"', '"J&#10;error: x&#x85;y"').replace(
        'effort="10.0"', 'effort="-1"', 1
    )
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    assert main(["import", "urdf", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.rstrip("\n").isprintable(), err
    assert "joint J\\nerror: x\\x85y/limit/effort: -1: must not be negative" in err


# --------------------------------------------------------------------------- RealAIGym YAML
BOMB = "a: &a [x, x]\nb: &b [*a, *a]\nc: &c [*b, *b]\nd: [*c, *c]\n"


@pytest.mark.parametrize(
    "edit, key, words",
    [
        (lambda t: BOMB + t, "yaml", "anchors and aliases are not allowed"),
        (
            lambda t: t.replace("g: 9.81", "g: !!python/object/apply:os.system [true]"),
            "yaml",
            "tag",
        ),
        (lambda t: t.replace("g: 9.81", "g: !!float 9.81"), "yaml", "tag !!float is not allowed"),
        (lambda t: t + "m1: 5.0\n", "m1", "duplicate key"),
        (lambda t: t.replace("g: 9.81", "g: .nan"), "g", "not a finite number"),
        (lambda t: t.replace("b1: 0.001", "b1: -1"), "b1", "must not be negative"),
        (lambda t: t.replace("tl1: 10.0", "tl1: 0"), "tl1", "must be positive"),
        (lambda t: t.replace("l1: 0.2", "l1: 1.0e+300"), "l1", "not a physical value"),
        (lambda t: t.replace("g: 9.81", "g: " + "9" * 400), "g", "not a finite number"),
    ],
)
def test_realaigym_file_refused_at_its_line(tmp_path, capsys, edit, key, words):
    """A RealAIGym file is read as the model files are: an anchor or alias (the bomb), a tag, a
    duplicate key (never last-wins) or a bad number is one located line, exit 2, nothing
    written."""
    from modelgen.cli import main

    bad = tmp_path / "model_parameters.yml"
    text = edit(RAG["1.0"].read_text())
    bad.write_text(text)
    out = tmp_path / "m.yaml"
    assert main(["import", "realaigym", str(bad), "--robot", "pendubot", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    where, _, rest = err[0].partition(f": {key}: ")
    assert rest and where.startswith(f"error: {bad}:")
    line = int(where.rsplit(":", 1)[1])
    assert 1 <= line <= text.count("\n")
    assert not out.exists()


def test_urdf_chain_of_prismatic_joints_only(tmp_path):
    """A chain without a revolute joint (the cart-pole's hinge made a horizontal slide): its
    only equilibrium is q = 0, found without a Newton step (none to take); the model loads."""
    from modelgen.model.load import load_text

    text = (DATA / "cartpole.urdf").read_text()
    old = '<joint name="hinge" type="continuous">'
    assert old in text
    path = tmp_path / "slides.urdf"
    path.write_text(text.replace(old, '<joint name="hinge" type="prismatic">'))
    made = import_urdf(str(path), control="none")
    spec = load_text(made)
    assert spec.coordinates == ("slider", "hinge")
    assert yaml.safe_load(made)["equilibria"] == {"down": {}}


@pytest.mark.parametrize(
    "old, new, key, words",
    [
        ('<parent link="base_link" />', "<parent />", "joint Joint1/parent/link", "missing"),
        ('<child link="Link1" />', "", "joint Joint1", "needs one <child>, has 0"),
        (
            '<joint name="Joint2" type="revolute">',
            '<joint name="Joint2">',
            "joint Joint2/type",
            "missing",
        ),
    ],
)
def test_urdf_structure_refused_at_its_line(tmp_path, capsys, old, new, key, words):
    """A joint without its parent's link, its child or its type: one located line, exit 2."""
    from modelgen.cli import main

    assert old in PENDUBOT_URDF
    path = tmp_path / "bad.urdf"
    path.write_text(PENDUBOT_URDF.replace(old, new, 1))
    assert main(["import", "urdf", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f": {key}: {words}" in err[0], err
    assert int(err[0].split(":")[2]) > 0


def _link_chain_urdf(n: int) -> str:
    """A planar chain of ``n`` revolute joints, each link a 0.1 kg rod 0.2 m long."""
    links = ['<link name="base"/>']
    joints = []
    for i in range(1, n + 1):
        links.append(
            f'<link name="l{i}"><inertial><origin xyz="0 0 -0.1"/><mass value="0.1"/>'
            '<inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.00001"/>'
            "</inertial></link>"
        )
        parent = "base" if i == 1 else f"l{i - 1}"
        z = "0" if i == 1 else "-0.2"
        joints.append(
            f'<joint name="j{i}" type="continuous"><parent link="{parent}"/>'
            f'<child link="l{i}"/><origin xyz="0 0 {z}"/><axis xyz="0 1 0"/></joint>'
        )
    body = "\n".join(links + joints)
    return f'<?xml version="1.0"?>\n<robot name="chain">\n{body}\n</robot>\n'


def test_urdf_longer_than_the_coordinate_cap_refused_before_the_kinematics(
    tmp_path, capsys, monkeypatch
):
    """A chain with more moving joints than a model may have coordinates (13 links) is refused
    at the first joint beyond the cap, before any kinematics is derived."""
    import modelgen.importers.urdf as urdf
    from modelgen.cli import main
    from modelgen.model.load import MAX_COORDINATES

    def no_kinematics(*args, **kwargs):
        raise AssertionError("the kinematics ran")

    monkeypatch.setattr(urdf, "_equilibria", no_kinematics)
    path = tmp_path / "chain.urdf"
    path.write_text(_link_chain_urdf(13))
    out = tmp_path / "chain.yaml"
    assert main(["import", "urdf", str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert f": joint j{MAX_COORDINATES + 1}: 13 moving joints" in err[0], err
    assert int(err[0].split(":")[2]) > 0
    assert not out.exists()


def test_imported_names_are_ones_the_model_reader_takes():
    """The importers' names pass the model reader's rules: no reserved identifier, no two
    names one macro apart in case, no model name the generated C cannot carry."""
    from modelgen.errors import ModelError
    from modelgen.importers.writer import identifier, model_name

    taken: set[str] = set()
    assert identifier("a", taken) == "a"
    assert identifier("A", taken) == "A_2"
    assert identifier("_Link", taken) == "n__Link"
    assert identifier("__x", taken) == "n___x"
    for name in ("m", "math", "_robot", "while"):
        with pytest.raises(ModelError):
            model_name(name, "r.urdf")
    assert model_name("pendubot", "r.urdf") == "pendubot"
