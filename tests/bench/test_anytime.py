"""The anytime benchmark's summary: an answer the budget by need extends is held to POLISH_MAX_S, every other
answer to the polish cap, so an extension neither hides a late answer nor reads as one."""

from bench.anytime import SERVED, summarise


def _row(part: str, latency_s: float, extended: str | None = None) -> dict:
    return {
        "polish_s": 5.0,
        "part": part,
        "latency_s": latency_s,
        "cpu_s": latency_s,
        "polish": "unchanged",
        "polish_time_s": latency_s,
        "gap_to_optimum_pct": 0.01,
        "certified_gap_pct": 0.05,
        "extended": extended,
    }


def test_an_extended_answer_is_held_to_polish_max_and_the_others_to_the_cap():
    why = "the certified gap was 0.3 % after the learned plan, above the 0.1 % target"
    rows = [_row("morning", 0.5), _row("midday", 0.6), _row("afternoon", SERVED.polish_max_s + 0.4, why)]
    block = summarise(rows, [5.0])["polish_5s"]
    assert block["targets_met"]["latency_max_le_cap_plus_1_s"]
    assert block["targets_met"]["latency_max_le_polish_max_plus_1_s_extended"]
    assert (block["afternoon"]["extended"], block["morning"]["extended"], block["all"]["extended"]) == (1, 0, 1)

    late = summarise([*rows, _row("midday", 7.0)], [5.0])["polish_5s"]["targets_met"]
    assert not late["latency_max_le_cap_plus_1_s"]  # not extended, yet past the cap
    too_long = summarise([*rows, _row("morning", SERVED.polish_max_s + 2, why)], [5.0])["polish_5s"]["targets_met"]
    assert not too_long["latency_max_le_polish_max_plus_1_s_extended"]
