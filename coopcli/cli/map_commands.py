"""Map commands: import-map, show-map, generate-map."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from coopcli.cli.choices import GeneratedFormat, MapFormat, Projection, SceneKind
from coopcli.cli.options import check_inputs, check_output, force_option, map_paths, maps_option, output_option, pair
from coopcli.errors import UsageError
from coopcli.report.resolution import DPI, DPI_RANGE, check_dpi


def import_map_cmd(
    output: Annotated[Path, output_option("scenario map JSON to write")],
    source: Annotated[Optional[Path], typer.Argument(help="OpenDRIVE .xodr, Lanelet2 .osm, openDD map_rdbN.sqlite or shapefile folder (or --map)", show_default=False)] = None,
    map_option: Annotated[Optional[Path], typer.Option("--map", help="the map to import (same as the argument)", metavar="MAP")] = None,
    origin: Annotated[Optional[str], typer.Option(help="LAT,LON [deg] projection origin (Lanelet2), e.g. 49.0,8.4")] = None,
    projection: Annotated[Projection, typer.Option(help="Lanelet2 projection")] = Projection.local,
    offset: Annotated[Optional[str], typer.Option(help="DX,DY [m] added to every map coordinate")] = None,
    junction: Annotated[Optional[str], typer.Option(help="junction id to use as the scene")] = None,
    center: Annotated[Optional[str], typer.Option(help="X,Y [m]: scene centre (with --radius)")] = None,
    radius: Annotated[Optional[float], typer.Option(min=1.0, help="scene radius [m] around --center (default 60)")] = None,
    priority_file: Annotated[Optional[Path], typer.Option(help="TOML: major_entries / major_roads override right of way")] = None,
    map_format: Annotated[MapFormat, typer.Option("--format", help="map format (auto: told by content)")] = MapFormat.auto,
    tracks: Annotated[Optional[Path], typer.Option(help="recording (any dataset layout) or tracks Parquet: the scene is where its vehicles pass")] = None,
    force: Annotated[bool, force_option()] = False,
) -> None:
    """Import a map: routes, conflict zones and right of way of one scene, as JSON."""
    if (source is None) == (map_option is None):
        raise UsageError("give the map to import once: as the argument MAP or with --map", where="coop import-map")
    src = source or map_option
    opts = dict(origin=pair(origin, "--origin"), offset=pair(offset, "--offset") or (0.0, 0.0),
                center=pair(center, "--center"))
    check_inputs([src] + ([priority_file] if priority_file else []) + ([tracks] if tracks else []))
    check_output(output, force)
    from coopcli.map.importer import ImportOptions, import_map, repair_summary
    from coopcli.map.scenario_io import save_scenario

    opts = ImportOptions(format=map_format.value, projection=projection.value, junction=junction, radius=radius,
                         priority_file=priority_file, **opts)
    if tracks is not None:
        from coopcli.datasets.scene_tracks import read_track_sample

        scenario = import_map(src, opts, tracks=lambda frame: read_track_sample(tracks, frame))
    else:
        scenario = import_map(src, opts)
    save_scenario(scenario, output)
    n_pairs = sum(len(z.priority) for z in scenario.conflict_zones)
    typer.echo(
        f"{output}: {scenario.kind.value}, {len(scenario.entries)} entries, {len(scenario.routes)} routes, "
        f"{len(scenario.conflict_zones)} conflict zones, {n_pairs} conflicting pairs{repair_summary(scenario)}"
    )


def show_map_cmd(
    output: Annotated[Path, output_option("picture to write (.png, .svg, .pdf); with several maps a folder for MAP-NAME.png each")],
    maps_arg: Annotated[Optional[list[str]], typer.Argument(help="scenario map JSON (from import-map); same as --map", show_default=False, metavar="MAP")] = None,
    maps: Annotated[Optional[list[str]], maps_option()] = None,
    dpi: Annotated[int, typer.Option(help=f"resolution of a PNG [dots per inch], {DPI_RANGE[0]}-{DPI_RANGE[1]}")] = DPI,
    label_routes: Annotated[bool, typer.Option("--label-routes", help="write route ids along the routes")] = False,
    labels: Annotated[bool, typer.Option("--labels/--no-labels", help="write zone, entry and exit ids (placed without overlap)")] = True,
    inset: Annotated[bool, typer.Option("--inset/--no-inset", help="a zoomed panel of the junction core beside the map when its zone ids crowd")] = True,
    center: Annotated[Optional[str], typer.Option(help="X,Y [m]: show only the square around this point (with --radius)")] = None,
    radius: Annotated[Optional[float], typer.Option(help="half side [m] of the square around --center")] = None,
    force: Annotated[bool, force_option()] = False,
) -> None:
    """Draw a scenario map: lanes, routes, conflict zones, stop and target lines, right of way."""
    check_dpi(dpi)
    if (center is None) != (radius is None):
        raise UsageError("give --center and --radius together", where="--center" if center is None else "--radius")
    centre = pair(center, "--center")
    paths = map_paths([*(maps_arg or []), *(maps or [])])
    pictures = [output] if len(paths) == 1 else [output / f"{p.stem}.png" for p in paths]
    for pic in pictures:
        check_output(pic, force)
    from coopcli.map.scenario_io import load_scenario
    from coopcli.report.map_plot import Crop, render_map

    crop = Crop(centre, radius) if centre is not None else None
    if len(paths) > 1:
        output.mkdir(parents=True, exist_ok=True)
    for path, pic in zip(paths, pictures):
        scenario = load_scenario(path)
        render_map(scenario, pic, dpi=dpi, label_routes=label_routes, labels=labels, inset=inset, crop=crop)
        typer.echo(f"{pic}: {scenario.name} ({scenario.kind.value})")


def generate_map_cmd(
    kind: Annotated[SceneKind, typer.Argument(help="the parametric scene kind")],
    output: Annotated[Path, output_option("map file to write (.xodr or, with --format lanelet2, .osm)")],
    map_format: Annotated[GeneratedFormat, typer.Option("--format", help="opendrive | lanelet2")] = GeneratedFormat.opendrive,
    force: Annotated[bool, force_option()] = False,
) -> None:
    """Write a parametric scene as OpenDRIVE or Lanelet2 (then `coop import-map` it)."""
    check_output(output, force)
    from coopcli.map.generate import GeneratedKind, GenerateParams, write_map

    write_map(GeneratedKind(kind.value), output, force=force, fmt=map_format.value)
    p = GenerateParams()
    origin = f" (import with --origin {p.origin_lat},{p.origin_lon})" if map_format is GeneratedFormat.lanelet2 else ""
    typer.echo(f"{output}: {kind.value}, {map_format.value}{origin}")
