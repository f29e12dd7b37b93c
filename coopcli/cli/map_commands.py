"""Map commands: import-map, show-map, generate-map."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from coopcli.cli.main import app
from coopcli.cli.options import check_output, pair


@app.command("import-map")
def import_map_cmd(
    map_file: Annotated[Path, typer.Argument(help="OpenDRIVE .xodr, Lanelet2 .osm, openDD map_rdbN.sqlite or shapefile folder")],
    output: Annotated[Path, typer.Option("-o", "--output", help="scenario map JSON to write")],
    origin: Annotated[Optional[str], typer.Option(help="LAT,LON projection origin (Lanelet2), e.g. 49.0,8.4")] = None,
    projection: Annotated[str, typer.Option(help="Lanelet2 projection: local | utm")] = "local",
    offset: Annotated[Optional[str], typer.Option(help="DX,DY [m] added to every map coordinate")] = None,
    junction: Annotated[Optional[str], typer.Option(help="junction id to use as the scene")] = None,
    center: Annotated[Optional[str], typer.Option(help="X,Y [m]: scene centre (with --radius)")] = None,
    radius: Annotated[Optional[float], typer.Option(help="scene radius [m] around --center (default 60)")] = None,
    priority_file: Annotated[Optional[Path], typer.Option(help="TOML: major_entries / major_roads override right of way")] = None,
    map_format: Annotated[str, typer.Option("--format", help="auto | opendrive | lanelet2 | opendd")] = "auto",
    tracks: Annotated[Optional[Path], typer.Option(help="recording (any dataset layout) or tracks Parquet: the scene is where its vehicles pass")] = None,
    force: Annotated[bool, typer.Option(help="overwrite an existing output")] = False,
) -> None:
    """Import a map: routes, conflict zones and right of way of one scene, as JSON."""
    from coopcli.map.importer import ImportOptions, import_map, repair_summary
    from coopcli.map.scenario_io import save_scenario

    check_output(output, force)
    opts = ImportOptions(
        format=map_format,
        origin=pair(origin, "--origin"),
        projection=projection,
        offset=pair(offset, "--offset") or (0.0, 0.0),
        junction=junction,
        center=pair(center, "--center"),
        radius=radius,
        priority_file=priority_file,
    )
    if tracks is not None:
        from coopcli.datasets.scene_tracks import read_track_sample

        scenario = import_map(map_file, opts, tracks=lambda frame: read_track_sample(tracks, frame))
    else:
        scenario = import_map(map_file, opts)
    save_scenario(scenario, output)
    n_pairs = sum(len(z.priority) for z in scenario.conflict_zones)
    typer.echo(
        f"{output}: {scenario.kind.value}, {len(scenario.entries)} entries, {len(scenario.routes)} routes, "
        f"{len(scenario.conflict_zones)} conflict zones, {n_pairs} conflicting pairs{repair_summary(scenario)}"
    )


@app.command("show-map")
def show_map_cmd(
    map_file: Annotated[Path, typer.Argument(help="scenario map JSON (from import-map)")],
    output: Annotated[Path, typer.Option("-o", "--output", help="picture to write (.png, .svg, .pdf)")],
    dpi: Annotated[int, typer.Option(help="resolution of a PNG (dots per inch, 20-1200)")] = 150,
    label_routes: Annotated[bool, typer.Option(help="write route ids along the routes")] = False,
    labels: Annotated[bool, typer.Option("--labels/--no-labels", help="write zone, entry and exit ids (placed without overlap)")] = True,
    inset: Annotated[bool, typer.Option("--inset/--no-inset", help="a zoomed panel of the junction core beside the map when its zone ids crowd")] = True,
    center: Annotated[Optional[str], typer.Option(help="X,Y (m): show only the square around this point (with --radius)")] = None,
    radius: Annotated[Optional[float], typer.Option(help="half side (m) of the square around --center")] = None,
    force: Annotated[bool, typer.Option(help="overwrite an existing output")] = False,
) -> None:
    """Draw a scenario map: lanes, routes, conflict zones, stop and target lines, right of way."""
    from coopcli.errors import UsageError
    from coopcli.map.scenario_io import load_scenario
    from coopcli.report.map_plot import Crop, check_dpi, render_map

    check_dpi(dpi)
    if (center is None) != (radius is None):
        raise UsageError("give --center and --radius together", where="--center" if center is None else "--radius")
    crop = Crop(pair(center, "--center"), radius) if center is not None else None
    check_output(output, force)
    scenario = load_scenario(map_file)
    render_map(scenario, output, dpi=dpi, label_routes=label_routes, labels=labels, inset=inset, crop=crop)
    typer.echo(f"{output}: {scenario.name} ({scenario.kind.value})")


@app.command("generate-map")
def generate_map_cmd(
    kind: Annotated[str, typer.Argument(help="main-road | t-junction | right-before-left | roundabout-3 | roundabout-4 | roundabout-5 | roundabout-two-lane | roundabout-junction | narrowing")],
    output: Annotated[Path, typer.Option("-o", "--output", help="map file to write (.xodr or, with --format lanelet2, .osm)")],
    map_format: Annotated[str, typer.Option("--format", help="opendrive | lanelet2")] = "opendrive",
    force: Annotated[bool, typer.Option(help="overwrite an existing output")] = False,
) -> None:
    """Write a parametric scene as OpenDRIVE or Lanelet2 (then `coop import-map` it)."""
    from coopcli.map.generate import FORMATS, GeneratedKind, GenerateParams, write_map

    try:
        gk = GeneratedKind(kind)
    except ValueError:
        raise typer.BadParameter(f"unknown kind '{kind}' (one of {', '.join(k.value for k in GeneratedKind)})", param_hint="KIND") from None
    if map_format not in FORMATS:
        from coopcli.errors import UsageError

        raise UsageError(f"unknown format '{map_format}' (one of {', '.join(FORMATS)})", where="--format")
    check_output(output, force)
    write_map(gk, output, force=force, fmt=map_format)
    p = GenerateParams()
    origin = f" (import with --origin {p.origin_lat},{p.origin_lon})" if map_format == "lanelet2" else ""
    typer.echo(f"{output}: {kind}, {map_format}{origin}")
