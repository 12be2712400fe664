"""The demo's loop, link and recording figures from its two nodes' reports (the nodes' --json objects)."""

from __future__ import annotations

from teleop.rt.demo_summary import link_summary, loop_summary, recording_summary


def node_report(lateness_p99_us, overruns, rtt_p50_us, rtt_p99_us, success_rate, lost, records, cycles):
    return {"loop": {"lateness_p50_us": 10.0, "lateness_p99_us": lateness_p99_us, "lateness_max_us": 900.0,
                     "overruns": overruns, "missed_deadlines": 3 * overruns},
            "link": {"rtt_p50_us": rtt_p50_us, "rtt_p99_us": rtt_p99_us, "success_rate": success_rate, "lost": lost},
            "recording": {"records": records, "cycles": cycles, "path": "x.mcap", "black_boxes": []}}


REPORTS = {"master": node_report(50.0, 2, 120.0, 400.0, 1.0, 0, 1000, 1000),
           "slave": node_report(80.0, 0, 100.0, 450.0, 0.97, 3, 1010, 1010)}


def test_loop_keeps_each_nodes_own_figures():
    loop = loop_summary(REPORTS)
    assert set(loop) == {"master", "slave"}
    assert loop["master"] == {"lateness_p50_us": 10.0, "lateness_p99_us": 50.0, "lateness_max_us": 900.0, "overruns": 2,
                              "missed_deadlines": 6, "cycle_us_p50": None, "cycle_us_p99": None, "phases": {}}
    assert loop["slave"]["lateness_p99_us"] == 80.0


def test_loop_carries_each_nodes_cycle_and_its_phases():
    phases = {"hal_read": {"p50_us": 80.0, "p99_us": 130.0, "max_us": 900.0, "mean_us": 85.2},
              "core": {"p50_us": 150.0, "p99_us": 220.0, "max_us": 1200.0, "mean_us": 152.9}}
    report = node_report(80.0, 0, 100.0, 450.0, 0.97, 3, 1010, 1010)
    report["loop"].update({"cycle_us_p50": 320.0, "cycle_us_p99": 450.0, "cycle_us_mean": 330.0, "phases": phases})
    loop = loop_summary({"slave": report})["slave"]
    assert (loop["cycle_us_p50"], loop["cycle_us_p99"], loop["phases"]) == (320.0, 450.0, phases)
    assert "cycle_us_mean" not in loop  # the demo's loop keeps the percentiles


def test_link_takes_the_worse_side_and_the_losses_of_both():
    assert link_summary(REPORTS) == {"rtt_p50_us": 120.0, "rtt_p99_us": 450.0, "success_rate": 0.97, "lost": 3}


def test_link_of_a_side_without_figures_is_the_other_sides():
    one = {"master": REPORTS["master"], "slave": {"link": {"rtt_p50_us": None, "rtt_p99_us": float("nan")}}}
    link = link_summary(one)
    assert link["rtt_p50_us"] == 120.0 and link["rtt_p99_us"] == 400.0


def test_recording_sums_both_nodes_and_names_a_short_one():
    rec = recording_summary(REPORTS)
    assert (rec["records"], rec["cycles"], rec["mismatch"]) == (2010, 2010, [])
    short = {**REPORTS, "slave": node_report(80.0, 0, 100.0, 450.0, 0.97, 3, 1009, 1010)}
    rec = recording_summary(short)
    assert rec["mismatch"] == ["slave"]
    assert rec["slave"]["records"] == 1009
    assert recording_summary({"master": REPORTS["master"]})["mismatch"] == []
    missing = recording_summary({"master": REPORTS["master"], "slave": {}})
    assert missing["records"] is None and missing["mismatch"] == ["slave"]


def test_a_node_far_behind_its_deadlines_is_warned_of_with_its_share_and_the_cpu_count():
    from teleop.rt.demo_summary import overload_warnings

    loop = {"master": {"missed_deadlines": 30}, "slave": {"missed_deadlines": 400}}
    recording = {"master": {"cycles": 970}, "slave": {"cycles": 600}}
    warnings = overload_warnings(loop, recording, 2)
    assert len(warnings) == 1  # the master's 3 % is within the bound
    assert warnings[0].startswith("the slave node missed 40 % of its deadlines (400 of 1000 periods)")
    assert "(2 CPUs)" in warnings[0]
    assert overload_warnings({"slave": {"missed_deadlines": None}}, recording, 2) == []
    assert overload_warnings(loop, {}, None) == []  # no cycles known: nothing to judge
