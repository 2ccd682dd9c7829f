"""One CLI convention: every command has a description and shows its defaults, the shared
flags, exit codes (0 ok, 1 bad input, 2 usage, 3 not achieved), clear errors without a
traceback, and strict JSON (no NaN/Infinity) from every command that writes JSON."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from oac_drake import __version__
from oac_drake.cli import build_parser, main
from oac_drake.jsonio import dumps, strict_loads, to_jsonable, write_json

#: commands that follow the convention (every command)
CONVENTION = ["primitives", "gng", "gng classify", "nim", "nim classify", "pose", "views",
              "grasps", "run", "birth", "station", "mvbb", "grasp-boxes"]


def _parsers():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    out = dict(sub.choices)
    for name in ("gng", "nim"):
        nested = next(a for a in out[name]._actions if a.dest.endswith("_action"))
        out[f"{name} classify"] = nested.choices["classify"]
    return parser, out


def test_every_command_has_a_description_defaults_in_help_and_exit_codes():
    _, parsers = _parsers()
    assert len(parsers) >= 14
    for name, p in parsers.items():
        assert p.description and len(p.description) > 20, name
        text = p.format_help()
        if name != "bench":
            assert "(default:" in text, name
    top = build_parser().format_help()
    for code in ("0", "1", "2", "3", "4"):
        assert f"\n  {code}  " in top
    for name in CONVENTION:
        opts = parsers[name]._option_string_actions
        for flag in ("--out", "--json", "--seed", "--quiet"):
            assert flag in opts, (name, flag)
        assert opts["--out"].default == "out/" + name.replace(" ", "_")


def test_version_and_usage_errors(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"oac-drake {__version__}"
    assert main(["pose", "--no-such-flag"]) == 2
    assert main([]) == 2


def test_json_writer_is_strict_and_converts_numpy():
    obj = {"a": np.float32(1.5), "b": np.int64(3), "c": np.array([1.0, np.nan, np.inf]),
           "d": float("-inf"), "e": (np.bool_(True), Path("x/y")), 7: None,
           "f": np.array([[1, 2]], np.int32)}
    text = dumps(obj)
    back = strict_loads(text)
    assert back == {"a": 1.5, "b": 3, "c": [1.0, None, None], "d": None, "e": [True, "x/y"],
                    "7": None, "f": [[1, 2]]}
    with pytest.raises(ValueError, match="NaN"):
        strict_loads('{"x": NaN}')
    with pytest.raises(TypeError, match=r"\$\.g: cannot write an object of type object"):
        to_jsonable({"g": object()})


def _strict(path) -> object:
    return json.loads(Path(path).read_text(),
                      parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """Small inputs for every command: a view set, an ar13 set, images, a stereo pair."""
    from oac_drake.memory.ar13 import make_synthetic_ar13

    d = tmp_path_factory.mktemp("cli")
    assert main(["views", "--objects", "box,ball", "--views", "6", "--size", "48", "--out",
                 str(d / "views"), "--no-progress", "--json", str(d / "views.json")]) == 0
    make_synthetic_ar13(d / "ar13", n_classes=3, size=128, seed=1)
    assert main(["primitives", "--scenario", "default", "--save-stereo", "--out",
                 str(d / "prim"), "--repeat", "1", "--no-html", "--quiet", "--json",
                 str(d / "prim.json")]) == 0
    return d


def test_every_command_that_writes_json_writes_strict_json(data, tmp_path):
    d = data
    views = json.loads((d / "views" / "index.json").read_text())
    img = d / "views" / views["views"][0]["file"]
    ar_img = next((d / "ar13").rglob("*.png"))
    js = {}

    def run(name, argv, rc=0):
        js[name] = tmp_path / f"{name}.json"
        got = main(argv + ["--json", str(js[name])] if "--json" not in argv else argv)
        assert got == rc, name

    run("primitives files", ["primitives", "--stereo", str(d / "prim" / "stereo"), "--out",
                             str(tmp_path / "p"), "--repeat", "1", "--no-html", "--quiet"])
    run("gng", ["gng", "--views", str(d / "views"), "--e-max", "3000", "--r", "600", "--out",
                str(tmp_path / "g"), "--quiet"])
    run("gng classify", ["gng", "classify", str(img), "--memory",
                         str(tmp_path / "g" / "view_memory.npz"), "--quiet"])
    run("nim", ["nim", "--dataset", str(d / "ar13"), "--s", "20", "--t", "10", "--patch-size",
                "32", "--scales", "3", "--out", str(tmp_path / "n"), "--quiet"])
    run("nim classify", ["nim", "classify", str(ar_img), "--memory",
                         str(tmp_path / "n" / "nim_memory.npz"), "--t", "10", "--quiet"])
    run("pose", ["pose", "--experiment", "blobs", "--levels", "1", "--particles", "64",
                 "--out", str(tmp_path / "po"), "--quiet"])
    run("grasp-boxes", ["grasp-boxes", "--object", "box"])
    run("grasps", ["grasps", str(js["grasp-boxes"]), "--out", str(tmp_path / "gr"),
                   "--quiet"])
    run("mvbb", ["mvbb", _points(tmp_path)])
    for name, path in js.items():
        doc = _strict(path)
        assert doc, name
    files = [d / "views.json", d / "prim.json", d / "views" / "index.json"]
    for f in files:
        _strict(f)
    # the scenario report has NaN-able fields (e.g. spacing of < 2 primitives): written as null
    rep = _strict(d / "prim.json")
    assert rep["command"] == "primitives" and rep["ok"] is True
    assert all(not (isinstance(v, float) and not math.isfinite(v)) for v in rep.values())


def _points(tmp_path) -> str:
    rng = np.random.default_rng(0)
    p = tmp_path / "pts.npy"
    np.save(p, rng.uniform(-0.05, 0.05, (400, 3)) * [1, 0.5, 0.3])
    return str(p)


BAD = [
    (["gng", "--views", "{t}/nope"], "nope"),
    (["gng", "classify", "{t}/img.png", "--memory", "{t}/nope.npz"], "nope.npz"),
    (["gng", "classify", "{t}/missing.png", "--memory", "{t}/prims.npz"], "expected a "
                                                                           "'view_memory'"),
    (["nim", "--dataset", "{t}/nope"], "nope"),
    (["nim", "classify", "{t}/img.png", "--memory", "{t}/junk.npz"], "junk.npz"),
    (["pose", "--model", "{t}/nope.npz", "--scene", "{t}"], "nope.npz"),
    (["pose", "--model", "{t}/prims.npz"], "--scene"),
    (["pose", "--experiment", "hexagon"], "hexagon"),
    (["primitives", "--stereo", "{t}"], "stereo.yaml"),
    (["views", "--objects", "no_such_object", "--views", "2"], "no_such_object"),
    (["grasps", "{t}/junk.npz"], "junk.npz"),
]


@pytest.mark.parametrize("argv,needle", BAD, ids=[" ".join(a[:2]) for a, _ in BAD])
def test_bad_input_exits_1_with_a_message_naming_it_and_no_traceback(tmp_path, capsys, argv,
                                                                     needle):
    from oac_drake.modelio import save_primitives
    from oac_drake.perception.types import Primitives3D

    cv2.imwrite(str(tmp_path / "img.png"), np.full((32, 32, 3), 80, np.uint8))
    (tmp_path / "junk.npz").write_bytes(b"junk")
    save_primitives(tmp_path / "prims.npz", Primitives3D.empty("O"))
    args = [a.replace("{t}", str(tmp_path)) for a in argv] + ["--out", str(tmp_path / "o")]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert needle.replace("{t}", str(tmp_path)) in err, err
    assert "Traceback" not in err and "error:" in err


def test_not_achieved_exits_3_with_reason_in_the_json(tmp_path, capsys):
    """A pose model that finds nothing of itself in a scene of another object: exit 3."""
    from oac_drake.modelio import save_primitives
    from oac_drake.perception.types import Primitives3D

    rng = np.random.default_rng(2)
    n = 60
    col = np.zeros((n, 3, 3))
    col[:, :, 0] = rng.uniform(0.6, 1.0, (n, 1))
    model = Primitives3D(rng.normal(0, 0.03, (n, 3)), rng.normal(size=(n, 3)),
                         rng.uniform(-3, 3, n), col, np.ones(n), np.full(n, 0.004), "O")
    scene = Primitives3D(rng.normal(0, 0.5, (12, 3)), rng.normal(size=(12, 3)),
                         rng.uniform(-3, 3, 12), rng.uniform(0, 1, (12, 3, 3)), np.ones(12),
                         np.full(12, 0.004), "W")
    save_primitives(tmp_path / "m.npz", model)
    save_primitives(tmp_path / "s.npz", scene)
    js = tmp_path / "r.json"
    rc = main(["pose", "--model", str(tmp_path / "m.npz"), "--scene", str(tmp_path / "s.npz"),
               "--levels", "1", "--particles", "64", "--min-inliers", "0.9", "--out",
               str(tmp_path / "o"), "--json", str(js), "--quiet"])
    assert rc == 3
    rep = _strict(js)
    assert rep["ok"] is False and rep["reason"]
    assert "did not achieve" in capsys.readouterr().err


def test_write_json_to_stdout(capsys):
    write_json("-", {"x": float("nan")})
    assert strict_loads(capsys.readouterr().out) == {"x": None}


@pytest.mark.slow
def test_station_and_birth_json_is_strict(tmp_path):
    """The commands of other owners that write JSON (station.json, birth.json, attempts.json)
    parse without NaN/Infinity too (birth: 3 frames, 2 attempts, to keep it short)."""
    assert main(["station", "--out", str(tmp_path / "s"), "--no-meshcat", "--quiet"]) == 0
    _strict(tmp_path / "s" / "station.json")
    rc = main(["birth", "--scenario", "default", "--out", str(tmp_path / "b"), "--frames", "3",
               "--max-attempts", "2", "--no-meshcat", "--quiet"])
    for f in ("birth.json", "attempts.json"):
        _strict(tmp_path / "b" / f)
    born = json.loads((tmp_path / "b" / "birth.json").read_text())["born"]
    assert rc == (0 if born else 3)          # the exit code says what the report says
