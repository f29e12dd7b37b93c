"""End-to-end tests of the map commands through the real `coop` edge.

Bad input runs `python -m coopcli.cli.main` in a subprocess, so what is tested is what a user sees:
`main()` turns a CoopError into one `coop: error: ...` line on stderr and exit code 2, and no output
(nor a temp file beside it) is left behind.
"""

from __future__ import annotations

import struct
import subprocess
import sys
import zlib
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from coopcli.cli.main import app

MAPS = Path(__file__).resolve().parents[2].parent / "shared/maps"
LANELET2_EXAMPLE = MAPS / "lanelet2/mapping_example.osm"
ESMINI = MAPS / "opendrive/esmini"

needs_maps = pytest.mark.skipif(not MAPS.is_dir(), reason=f"shared maps not found at {MAPS}")

# A tiny valid OpenDRIVE document: one straight 20 m road, one driving lane. The bad-input files
# below are this document with one thing broken.
LANES = (
    '<lanes><laneSection s="0"><center><lane id="0" type="none"/></center>'
    '<right><lane id="-1" type="driving"><width sOffset="0" a="3" b="0" c="0" d="0"/></lane></right>'
    "</laneSection></lanes>"
)
FIRST = '<geometry s="0" x="0" y="0" hdg="0" length="5"><line/></geometry>'
SECOND = '<geometry s="5" x="5" y="0" hdg="0" length="15"><line/></geometry>'


def road_doc(second: str = SECOND, extra: str = "") -> str:
    return (
        '<?xml version="1.0"?>\n<OpenDRIVE><header revMajor="1" revMinor="4"/>'
        f'<road id="12" length="20" junction="-1">{extra}<planView>{FIRST}{second}</planView>{LANES}</road>'
        "</OpenDRIVE>\n"
    )


def billion_laughs() -> str:
    ents = '<!ENTITY lol "lol">' + "".join(
        f'<!ENTITY lol{i} "{("&lol" + (str(i - 1) if i > 1 else "") + ";") * 10}">' for i in range(1, 10)
    )
    return f'<?xml version="1.0"?>\n<!DOCTYPE OpenDRIVE [{ents}]>\n<OpenDRIVE><header>&lol9;</header></OpenDRIVE>\n'


def tiny_png() -> bytes:
    """A real 1x1 grey PNG."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\x00\x80")) + chunk(b"IEND", b"")


def coop(*args: str | Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "coopcli.cli.main", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


def assert_one_error_line(res: subprocess.CompletedProcess[str], *fragments: str) -> str:
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    assert "Traceback" not in res.stderr, res.stderr
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("coop: error: "), lines[0]
    for f in fragments:
        assert f in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def out_dir(tmp_path: Path) -> Path:
    d = tmp_path / "out"
    d.mkdir()
    return d


def write(tmp_path: Path, name: str, content: str | bytes) -> Path:
    p = tmp_path / name
    p.write_bytes(content if isinstance(content, bytes) else content.encode())
    return p


# --- bad map files: one line naming the file, exit 2, no output ---------------------------------

TEXT = road_doc()
BAD_FILES = {
    "truncated XML": ("truncated.xodr", TEXT[: len(TEXT) // 2], ("not well-formed XML",)),
    "missing attribute": (
        "no_hdg.xodr",
        road_doc('<geometry s="5" x="5" y="0" length="15"><line/></geometry>'),
        ("'hdg'", "road 12"),
    ),
    "unknown geometry record": (
        "clothoid.xodr",
        road_doc('<geometry s="5" x="5" y="0" hdg="0" length="15"><clothoid k="1"/></geometry>'),
        ("unknown geometry record <clothoid>",),
    ),
    "unknown speed unit": (
        "furlongs.xodr",
        road_doc(extra='<type s="0" type="town"><speed max="50" unit="furlong/fortnight"/></type>'),
        ("unknown speed unit 'furlong/fortnight'",),
    ),
    "entity bomb": ("laughs.xodr", billion_laughs(), ("entit",)),
    "random text": ("notes.xodr", "Shopping list: eggs, milk, 3 lanes of bread.\n" * 20, ("not a map",)),
    "png picture": ("picture.png", tiny_png(), ("not a map",)),
    "non-OpenDRIVE XML": (
        "drawing.xml",
        '<?xml version="1.0"?>\n<svg xmlns="http://www.w3.org/2000/svg"><rect width="1" height="1"/></svg>\n',
        ("neither OpenDRIVE",),
    ),
    "single road, no scene": ("one_road.xodr", road_doc(), ("no junction",)),
}


@pytest.mark.parametrize("case", list(BAD_FILES), ids=list(BAD_FILES))
def test_bad_map_file_gives_one_line_and_no_output(tmp_path, out_dir, case):
    name, content, fragments = BAD_FILES[case]
    src = write(tmp_path, name, content)
    out = out_dir / "scene.json"
    res = coop("import-map", src, "-o", out, cwd=tmp_path)
    assert_one_error_line(res, name, *fragments)
    assert not out.exists()
    assert list(out_dir.iterdir()) == []  # no temp file left either


def test_osm_forced_as_opendrive(tmp_path, out_dir):
    src = write(tmp_path, "tiny.osm", '<?xml version="1.0"?><osm version="0.6"><node id="1" lat="49" lon="8.4"/></osm>\n')
    out = out_dir / "scene.json"
    res = coop("import-map", src, "-o", out, "--format", "opendrive", cwd=tmp_path)
    assert_one_error_line(res, "tiny.osm", "not an OpenDRIVE file")
    assert list(out_dir.iterdir()) == []


def test_missing_input_file(tmp_path, out_dir):
    out = out_dir / "scene.json"
    res = coop("import-map", tmp_path / "nowhere.xodr", "-o", out, cwd=tmp_path)
    assert_one_error_line(res, "nowhere.xodr", "not found")
    assert list(out_dir.iterdir()) == []


# --- maps that read but need the right options -------------------------------------------------


@needs_maps
def test_lanelet2_without_origin(tmp_path, out_dir):
    out = out_dir / "scene.json"
    res = coop("import-map", LANELET2_EXAMPLE, "-o", out, cwd=tmp_path)
    assert_one_error_line(res, "mapping_example.osm", "--origin")
    assert list(out_dir.iterdir()) == []


@needs_maps
def test_lanelet2_origin_that_does_not_fit(tmp_path, out_dir):
    out = out_dir / "scene.json"
    res = coop("import-map", LANELET2_EXAMPLE, "-o", out, "--origin", "0,0", cwd=tmp_path)
    assert_one_error_line(res, "mapping_example.osm", "does not fit")
    assert list(out_dir.iterdir()) == []


@needs_maps
def test_unknown_junction(tmp_path, out_dir):
    out = out_dir / "scene.json"
    res = coop("import-map", ESMINI / "simple_4way_intersection.xodr", "-o", out, "--junction", "nope", cwd=tmp_path)
    assert_one_error_line(res, "simple_4way_intersection.xodr", "'nope'")
    assert list(out_dir.iterdir()) == []


@needs_maps
def test_multi_junction_map_needs_a_scene_choice(tmp_path, out_dir):
    out = out_dir / "scene.json"
    res = coop("import-map", ESMINI / "multi_intersections.xodr", "-o", out, cwd=tmp_path)
    line = assert_one_error_line(res, "multi_intersections.xodr", "--junction")
    for jid in ("146", "148", "150", "152", "154"):  # the message lists the junctions to choose from
        assert jid in line, line
    assert list(out_dir.iterdir()) == []


# --- option and output errors --------------------------------------------------------------------


def test_existing_output_without_force_is_untouched(tmp_path, out_dir):
    src = write(tmp_path, "one_road.xodr", road_doc())
    out = out_dir / "scene.json"
    out.write_text("precious\n")
    res = coop("import-map", src, "-o", out, cwd=tmp_path)
    assert_one_error_line(res, "scene.json", "--force")
    assert out.read_text() == "precious\n"
    assert list(out_dir.iterdir()) == [out]


@pytest.mark.parametrize("value", ["1,x", "1", "1,2,3", ""])
def test_malformed_center_is_a_usage_error(tmp_path, out_dir, value):
    src = write(tmp_path, "one_road.xodr", road_doc())
    out = out_dir / "scene.json"
    res = coop("import-map", src, "-o", out, "--center", value, cwd=tmp_path)
    assert_one_error_line(res, "--center", "two numbers as A,B")
    assert list(out_dir.iterdir()) == []


# --- happy paths ---------------------------------------------------------------------------------


def test_generate_import_show(tmp_path):
    xodr, scene, picture = tmp_path / "main-road.xodr", tmp_path / "main-road.json", tmp_path / "main-road.png"
    for args in (
        ("generate-map", "main-road", "-o", xodr),
        ("import-map", xodr, "-o", scene),
        ("show-map", scene, "-o", picture),
    ):
        res = coop(*args, cwd=tmp_path)
        assert res.returncode == 0, (args, res.stdout, res.stderr)
        assert res.stdout.strip(), args
    assert xodr.stat().st_size > 0 and scene.stat().st_size > 0
    assert picture.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["main-road.json", "main-road.png", "main-road.xodr"]


def test_import_is_byte_identical(tmp_path):
    runner = CliRunner()
    xodr = tmp_path / "t.xodr"
    assert runner.invoke(app, ["generate-map", "t-junction", "-o", str(xodr)]).exit_code == 0
    sources = [xodr] + ([ESMINI / "simple_4way_intersection.xodr"] if ESMINI.is_dir() else [])
    for src in sources:
        a, b = tmp_path / f"{src.stem}_a.json", tmp_path / f"{src.stem}_b.json"
        for out in (a, b):
            res = runner.invoke(app, ["import-map", str(src), "-o", str(out)])
            assert res.exit_code == 0, res.output
        assert a.read_bytes() == b.read_bytes(), src


# --- help ----------------------------------------------------------------------------------------


def registered_commands() -> dict:
    group = typer.main.get_command(app)
    return dict(group.commands)


def test_the_map_commands_are_registered():
    assert {"import-map", "show-map", "generate-map"} <= set(registered_commands())


def test_app_help():
    res = CliRunner().invoke(app, ["--help"])
    assert res.exit_code == 0, res.output
    for name in registered_commands():
        assert name in res.output


@pytest.mark.parametrize("name", sorted(registered_commands()))
def test_every_command_has_help(name):
    cmd = registered_commands()[name]
    assert (cmd.help or "").strip(), f"command '{name}' has no help text (give it a docstring)"
    res = CliRunner().invoke(app, [name, "--help"])
    assert res.exit_code == 0, res.output
    assert cmd.help.strip().splitlines()[0][:40] in " ".join(res.output.split()), res.output
