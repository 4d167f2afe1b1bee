"""The paper's figures that REPORT.md sets beside a study's (facts copied from its tables and
text, "Results and Discussion"; percent unless stated; None = not applicable, "--" in the paper)."""

from __future__ import annotations

MODEL_LABELS: dict[str, str] = {
    "gat": "GAT",
    "attn-lstm": "Attention-LSTM",
    "gnn-bilstm": "GNN+LSTM",
    "stgcn": "STGNN",
    "dysat": "DySAT",
    "tgn": "TGN",
    "mr-tgn": "MR-TGN",
}
"""Display names, as the paper's tables spell them."""

PhasePair = tuple[float | None, float | None]  # (TA, IP) in percent

PAPER_FULL_HISTORY: dict[str, dict[str, PhasePair]] = {
    "gat": {"1": (95.0, 70.1), "2": (89.2, 81.5), "3": (82.7, 85.6), "overall": (89.0, 79.1)},
    "attn-lstm": {"1": (None, 69.4), "2": (None, 85.3), "3": (None, 90.8), "overall": (None, 81.8)},
    "gnn-bilstm": {"1": (93.1, 70.8), "2": (90.8, 86.9), "3": (89.5, 91.7), "overall": (91.1, 83.1)},
    "stgcn": {"1": (94.8, 73.6), "2": (92.5, 88.4), "3": (91.8, 94.1), "overall": (93.0, 84.8)},
    "dysat": {"1": (91.7, 74.2), "2": (93.0, 90.6), "3": (93.5, 95.2), "overall": (92.8, 89.3)},
    "tgn": {"1": (95.2, 75.6), "2": (95.1, 92.8), "3": (95.5, 96.2), "overall": (95.3, 91.5)},
    "mr-tgn": {"1": (96.3, 78.9), "2": (96.8, 94.7), "3": (97.1, 97.4), "overall": (96.7, 92.7)},
}
"""Paper, table "Phase-wise TA and IP accuracy ... under the full-history observation setting"."""

PAPER_FROM_PHASE_2: dict[str, dict[str, PhasePair]] = {
    "gat": {"2": (84.1, 76.2), "3": (79.5, 82.8), "overall": (81.8, 79.5)},
    "attn-lstm": {"2": (None, 77.8), "3": (None, 83.9), "overall": (None, 80.8)},
    "gnn-bilstm": {"2": (86.2, 81.3), "3": (86.9, 88.1), "overall": (86.6, 84.7)},
    "stgcn": {"2": (87.4, 82.6), "3": (87.8, 88.9), "overall": (87.6, 85.8)},
    "dysat": {"2": (88.1, 84.4), "3": (90.2, 92.3), "overall": (89.2, 88.4)},
    "tgn": {"2": (90.8, 87.5), "3": (93.1, 94.0), "overall": (92.0, 90.8)},
    "mr-tgn": {"2": (93.5, 90.6), "3": (95.4, 93.1), "overall": (94.5, 91.4)},
}
"""Paper, table "Phase-wise TA and IP accuracy ... when observation begins from Phase 2"."""

PAPER_ABLATION: dict[str, tuple[float, float]] = {
    "full": (92.73, 0.37),
    "no-role-memory": (90.72, 0.51),
    "no-node-memory": (82.36, 0.83),
    "no-attention": (87.91, 0.64),
    "no-team-head": (89.43, 0.56),
}
"""Paper, table "Ablation study results": intent accuracy (%) mean +- std."""

ABLATION_LABELS: dict[str, str] = {
    "full": "MR-TGN (Full)",
    "no-role-memory": "w/o Global Role Memory",
    "no-node-memory": "w/o Node Memory",
    "no-attention": "w/o Attention",
    "no-team-head": "w/o Team Assignment Head",
}

PAPER_ECS_COUNTS: dict[str, dict[str, int]] = {
    "mr-tgn": {"within_5": 8, "within_10": 11, "within_15": 12, "within_20": 13},
    "tgn": {"within_5": 6, "within_10": 9},
    "gat": {"within_5": 0},
}
"""Paper, text on the cumulative-ECS figure: agents (of 13) whose intent is first correct within
5 / 10 / 15 / 20 samples. The paper gives no other counts."""

PAPER_ECS_AGENTS = 13
PAPER_K = 8
"""The paper selects K = 8 from its sensitivity figure (no table of numbers)."""

PAPER_EPOCHS = 100
