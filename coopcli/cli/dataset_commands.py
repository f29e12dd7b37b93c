"""Dataset commands: import-dataset."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from coopcli.cli.choices import DatasetFormat
from coopcli.cli.options import check_inputs, check_output, force_option, maps_option, one_map, output_option, pair
from coopcli.cli.progress import progress
from coopcli.text import plural


def import_dataset_cmd(
    path: Annotated[Path, typer.Argument(help="recording file or folder: inD/levelX data folder, openDD trajectories sqlite, INTERACTION vehicle_tracks_NNN.csv")],
    maps: Annotated[list[str], maps_option("scenario map JSON (from import-map) to associate the tracks with")],
    output: Annotated[Path, output_option("Parquet file of associated tracks to write")],
    dataset_format: Annotated[DatasetFormat, typer.Option("--format", help="recording layout (auto: told by the files)")] = DatasetFormat.auto,
    recordings: Annotated[Optional[str], typer.Option(help="selection of recordings, e.g. 07-17 or 07,09 or rdb1_3")] = None,
    offset: Annotated[Optional[str], typer.Option(help="DX,DY [m] added to every track position (after the known frame offsets)")] = None,
    force: Annotated[bool, force_option()] = False,
) -> None:
    """Import drone recordings: canonical tracks, aligned with a map, each vehicle on its route."""
    shift = pair(offset, "--offset") or (0.0, 0.0)
    map_file = one_map(maps)
    check_inputs([path], "recording file or folder")
    check_output(output, force)
    from coopcli.datasets.associate import merged_reasons, unassociated_text
    from coopcli.datasets.detect import find_recordings
    from coopcli.datasets.importer import RecordingReport, import_recordings
    from coopcli.fileio import atomic_write
    from coopcli.map.scenario_io import load_scenario

    scenario = load_scenario(map_file)
    refs = find_recordings(path, dataset_format.value, recordings)
    lines: list[str] = []
    with progress("import", total=len(refs), unit="recordings") as bar:

        def done(r: RecordingReport) -> None:
            s = r.summary
            share = f"{100 * s.associated_share:.1f} %" if s.vehicles_in_scene else "n/a"
            lines.append(
                f"{r.recording_id} ({r.format}): {s.tracks} tracks, {s.vehicles} vehicles "
                f"({s.vehicles_in_scene} in the scene), {share} associated, {s.vrus} VRUs kept aside"
                + (f", {s.others} others kept aside" if s.others else "")
                + (f"; without a route: {unassociated_text(s.unassociated)}" if s.unassociated else "")
            )
            bar.advance()

        tracks, reports = import_recordings(refs, scenario, shift, on_recording=done)
    atomic_write(output, lambda tmp: tracks.to_parquet(tmp, index=False))
    for line in lines:
        typer.echo(line)
    n_assoc = sum(r.summary.associated for r in reports)
    n_scene = sum(r.summary.passing for r in reports)
    total = f"{100 * n_assoc / n_scene:.1f} %" if n_scene else "n/a"
    reasons = merged_reasons([r.summary for r in reports])
    typer.echo(f"{output}: {plural(len(reports), 'recording')}, {plural(len(tracks), 'sample')}, {n_assoc}/{n_scene} "
               f"vehicles passing the scene associated ({total})"
               + (f"; without a route: {unassociated_text(reasons)}" if reasons else ""))
