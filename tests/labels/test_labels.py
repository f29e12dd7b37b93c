"""Label extraction on a hand-made two-vehicle crossing and on synthetic recordings."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from coopcli.labels import Labels, TracksError, extract_labels, read_labels, write_labels
from tests.prediction.scenes import crossing


def _track(rec, tid, route, s0, v_of_t, t, length=4.5):
    s = s0 + np.concatenate([[0.0], np.cumsum(0.5 * (v_of_t[1:] + v_of_t[:-1]) * np.diff(t))])
    return pd.DataFrame({"recording_id": rec, "track_id": tid, "t": t, "x": 0.0, "y": 0.0, "heading": 0.0,
                         "v": v_of_t, "a": 0.0, "length": length, "width": 1.8, "agent_class": "car",
                         "route_id": route, "s": s, "lateral": 0.0})


def two_vehicle_crossing(rec="r0"):
    """main (priority) drives through at 10 m/s; side brakes to a stop before the zone, then goes."""
    m = crossing()
    z = m.conflict_zones[0]
    t = np.round(np.arange(0, 20.0001, 0.04), 6)
    main = _track(rec, "a", "main", z.lines("main").s_stop - 40.0, np.full(len(t), 10.0), t)
    # side: 8 m/s, brakes at 1.6 m/s^2 from t=0 to stop at t=5 s (32 m..., stops 20 m later), waits, accelerates
    v = np.where(t < 5.0, 8.0 - 1.6 * t, 0.0)
    v = np.where(t > 6.0, np.minimum(1.5 * (t - 6.0), 8.0), v)
    side = _track(rec, "b", "side", z.lines("side").s_stop - 2.25 - 21.0, v, t)
    return m, pd.concat([main, side], ignore_index=True)


def test_events_and_precedence_on_two_vehicle_crossing():
    m, tracks = two_vehicle_crossing()
    lab = extract_labels(tracks, m)
    assert isinstance(lab, Labels)
    ev = lab.events.set_index("track_id")
    z = m.conflict_zones[0]
    # main's front reaches the stop line after 40 - 2.25 m at 10 m/s
    assert ev.loc["a", "entry_t"] == pytest.approx((40.0 - 2.25) / 10.0, abs=0.06)
    lz = z.lines("main").s_target - z.lines("main").s_stop
    assert ev.loc["a", "exit_t"] == pytest.approx((40.0 + lz + 2.25) / 10.0, abs=0.06)
    assert ev.loc["b", "entry_t"] > 6.0
    assert not ev["entry_before_start"].any()
    pr = lab.precedence
    assert len(pr) == 1
    row = pr.iloc[0]
    assert (row["high_track"], row["low_track"], bool(row["high_first"])) == ("a", "b", True)
    assert row["pet"] == pytest.approx(ev.loc["b", "entry_t"] - ev.loc["a", "exit_t"])
    assert lab.counts["main_road"]["precedence"] == 1


def test_gap_samples_only_for_the_yielding_vehicle():
    m, tracks = two_vehicle_crossing()
    lab = extract_labels(tracks, m)
    g = lab.gap
    assert len(g) > 10
    assert set(g["track_i"]) == {"b"} and set(g["track_j"]) == {"a"}
    assert not g["i_first"].any()
    assert (g["d_stop_i"] > 0).all() and (g["d_stop_i"] <= 50).all()
    assert np.allclose(np.diff(g["t"]), 0.2, atol=1e-6)  # one sample per 0.2 s
    # features follow the protocol: d_targ_i > d_stop_i, speeds of the observed frame
    assert (g["d_targ_i"] > g["d_stop_i"]).all()
    assert g["v_j"].to_numpy() == pytest.approx(10.0, abs=0.1)


def test_waiting_vehicle_whose_track_ends_before_the_zone_still_gives_labels():
    """The side car is still waiting when its track (the recording) ends: it let main go first."""
    m, tracks = two_vehicle_crossing()
    tracks = tracks[(tracks["track_id"] == "a") | (tracks["t"] <= 5.6)]
    lab = extract_labels(tracks, m)
    ev = lab.events.set_index("track_id")
    assert bool(ev.loc["b", "entry_after_end"]) and np.isnan(ev.loc["b", "entry_t"])
    pr = lab.precedence
    assert len(pr) == 1 and bool(pr["high_first"].iat[0]) and bool(pr["censored"].iat[0])
    assert np.isnan(pr["pet"].iat[0])
    g = lab.gap
    assert len(g) > 5 and set(g["track_i"]) == {"b"} and not g["i_first"].any()
    # main's track ends before it enters, side had not entered either: no order, no label
    early = tracks[tracks["t"] <= 3.0]
    lab2 = extract_labels(early, m)
    assert len(lab2.precedence) == 0 and len(lab2.gap) == 0


def test_acc_samples_have_the_mlp_features_and_observed_acceleration():
    m, tracks = two_vehicle_crossing()
    acc = extract_labels(tracks, m).acc
    b = acc[acc["track_id"] == "b"].set_index("t")
    assert b.loc[2.0, "a"] == pytest.approx(-1.6, abs=0.1)
    assert b.loc[2.0, "must_stop"] == 1.0  # it yields to a: the observed decision
    a = acc[acc["track_id"] == "a"]
    assert a["a"].abs().max() < 0.05 and (a["must_stop"] == 0).all()
    assert {"d_stop", "v", "v_max", "heading_change", "d_lead", "v_lead", "must_stop", "v_conf", "d_stop_conf"} <= set(acc)


def test_files_round_trip(tmp_path):
    m, tracks = two_vehicle_crossing()
    lab = extract_labels(tracks, m)
    write_labels(lab, tmp_path / "lab")
    back = read_labels(tmp_path / "lab")
    pd.testing.assert_frame_equal(back["precedence"], lab.precedence)
    assert (tmp_path / "lab" / "counts.json").is_file()


def test_bad_tracks_raise_tracks_error():
    m, tracks = two_vehicle_crossing()
    with pytest.raises(TracksError, match="route_id"):
        extract_labels(tracks.drop(columns=["route_id"]), m)
    with pytest.raises(TracksError, match="not in map"):
        extract_labels(tracks.assign(route_id="nowhere"), m)
    with pytest.raises(TracksError, match="no track"):
        extract_labels(tracks.assign(route_id=None), m)


def test_synthetic_roundabout_labels_have_both_outcomes():
    from coopcli.evaluation.synthetic import synthetic_tracks
    from tests.prediction.scenes import shipped

    m = shipped("roundabout-4")
    lab = extract_labels(synthetic_tracks(m, 1, duration=35.0, flow=0.15, seed=3), m)
    assert lab.counts["roundabout"]["gap"] > 0
    assert 0 < lab.gap["i_first"].mean() < 1
    assert (lab.gap["scene_kind"] == "roundabout").all()


def test_a_queued_vehicle_behind_one_before_the_line_gives_no_gap_samples():
    """c follows b on the side road 10 m behind. While main approaches, b has not reached its stop
    line: b faces the gap, c only follows b, so only b gives gap samples (first_in_line)."""
    from coopcli.labels.extract import LabelParams
    from coopcli.labels.samples import SampleParams

    m, tracks = two_vehicle_crossing()
    b = tracks[tracks["track_id"] == "b"]
    tracks = pd.concat([tracks, b.assign(track_id="c", s=b["s"] - 10.0)], ignore_index=True)
    g = extract_labels(tracks, m).gap
    assert set(g["track_i"]) == {"b"} and len(g) > 10
    every = extract_labels(tracks, m, LabelParams(samples=SampleParams(first_in_line=False))).gap
    assert set(every["track_i"]) == {"b", "c"}  # without the rule the queued vehicle's frames were samples too
    assert len(every[every["track_i"] == "c"]) == len(g)
