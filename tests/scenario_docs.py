"""Scenario documents shared by several test modules (imported by name: pytest puts tests/ on
sys.path, as there is no tests/__init__.py)."""

from __future__ import annotations


def sss_and_nm_scenario(scenario_id: str) -> dict:
    """A 3 s explicit scenario: an SSS team of four against a ground target and one NM aircraft
    that leaves at 2 s."""
    base = {"airframe": "f16", "alt_m": 3000.0, "heading_deg": 0.0, "speed_mps": 220.0}
    roles = ["striker", "left_flanker", "right_flanker", "decoy"]
    return {
        "scenario": {"id": scenario_id, "seed": 5, "duration_s": 3.0},
        "origin": {"lat_deg": 36.0, "lon_deg": -115.0},
        "targets": [{"id": "T1", "kind": "ground", "x_m": 0.0, "y_m": 15000.0}],
        "teams": [
            {"id": 1, "mission": "SSS", "target": "T1",
             "aircraft": [{**base, "id": k + 1, "role": r, "x_m": 300.0 * k, "y_m": -300.0 * (k > 0)}
                          for k, r in enumerate(roles)]},
            {"id": 2, "mission": "NM", "params": {"pattern": "loiter"},
             "aircraft": [{**base, "id": 9, "role": "nm", "x_m": -8000.0, "y_m": 0.0, "exit_s": 2.0}]},
        ],
    }
