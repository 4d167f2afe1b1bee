"""``ModelConfig``: every architecture hyper-parameter and design switch of the model stage.

Defaults are the paper's hyper-parameter table (embedding and memory dimension 32, 4 attention
heads, dropout 0.3, K = 8 role prototypes, temporal window 20). Ablations of MR-TGN are the four
``use_*`` switches; the registry (``model/registry.py``) forces the switches that a baseline does
not have (e.g. ``gat`` has no node memory), so a resolved config always tells the truth about
the model it built. ``scenarios/presets/paper-letter.toml`` sets every default that departs from
the paper back to its letter; the switches that lost on validation are retired
(``model/storedconfig.py`` reads the runs that stored them).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

from mrtgn.errors import MrtgnError

FuseKind = Literal["concat", "sum", "gate"]
SimilarityKind = Literal["cosine", "dot"]
TeamScoreKind = Literal["distance", "bilinear"]
TeamDecoderKind = Literal["components", "average-linkage"]
InputFeaturesKind = Literal["paper", "invariant"]

_CHOICES: dict[str, tuple[str, ...]] = {
    "fuse": ("concat", "sum", "gate"),
    "role_similarity": ("cosine", "dot"),
    "team_score": ("distance", "bilinear"),
    "team_decoder": ("components", "average-linkage"),
    "input_features": ("paper", "invariant"),
}


@dataclass(frozen=True)
class ModelConfig:
    """Hyper-parameters and design switches shared by every registered model."""

    # --- sizes (paper table) -------------------------------------------------------------------
    embed_dim: int = 32
    """Node embedding dimension d (z_i and h_i); split evenly over the attention heads."""
    memory_dim: int = 32
    """TGN node memory dimension (s_i)."""
    message_dim: int = 32
    """Raw message dimension (output and hidden width of MLP_m)."""
    num_heads: int = 4
    """Attention heads (paper: 4); ``embed_dim`` must be divisible by it."""
    dropout: float = 0.3
    """Dropout on the encoder output z (paper: 0.3), applied once: the team head and the role
    module (hence h and the intent head) see the same dropped z. Not applied inside the
    recurrence, so memory, messages and carried state do not depend on the dropout draw."""
    num_prototypes: int = 8
    """K, the number of global role prototypes (paper: 8)."""
    window: int = 20
    """Temporal window length in samples (paper: 20): the training window (TBPTT) and the past
    window [t-window+1, t] seen by the windowed baselines (GNN+BiLSTM, DySAT, and the temporal
    attention of Attention-LSTM)."""

    # --- ablations of MR-TGN ---------------------------------------------------------------------
    use_role_memory: bool = True
    """Global meta-role module; False gives h = z ("w/o global role memory", = TGN)."""
    use_node_memory: bool = True
    """TGN memory + raw message store; False gives c_i = x_i ("w/o node memory")."""
    use_attention: bool = True
    """Multi-head temporal attention; False averages the same value projections over the
    neighbours ("w/o attention")."""
    use_team_head: bool = True
    """Team-assignment head; False: no team loss, each agent's intent from its own h, no
    partition at decode (team_pred = -1) ("w/o team head")."""

    # --- design switches -----------------------------------------------------------------------
    input_features: InputFeaturesKind = "invariant"
    """What the model sees (``mrtgn.dataset.inputs``): ``paper`` = the stored node (10) and edge
    (11) features as the paper defines them; ``invariant`` = features that do not identify a
    scenario (no absolute x, y, heading or horizontal velocity; edges in the observing agent's
    frame; 6 node / 11 edge features), normalised on the run's training split. Chosen on
    validation: docs/results/levers/README.md, "What each lever bought" (scenario-invariant
    features)."""
    behaviour_window: int = 20
    """L, the behavioural observation horizon of the role module, in samples (the paper does not
    give L; the temporal window length is used)."""
    role_similarity: SimilarityKind = "cosine"
    """sim(b_i, r_k) in the soft role assignment."""
    role_temperature: float = 0.1
    """tau in alpha_ik = softmax_k(sim(b_i, r_k) / tau)."""
    fuse: FuseKind = "concat"
    """Fuse(z, r): ``concat`` = ReLU(W [z || r] + b), ``sum`` = z + r, ``gate`` =
    a * z + (1 - a) * r with a = sigmoid(W [z || r] + b)."""
    team_score: TeamScoreKind = "distance"
    """Pairwise same-team logit from z: ``distance`` = beta - ||P z_i - P z_j||^2 / d (clusters are
    balls, close to transitive), ``bilinear`` = (P z_i) . (P z_j) / sqrt(d) + beta."""
    team_dim: int = 16
    """Width of the team projection P."""
    team_head_hidden: int = 32
    """0: P is linear (the paper's pairwise head); > 0: P is an MLP with this hidden width, so
    the team head carves its own team space out of z instead of bending z towards it. Chosen on
    validation: docs/results/levers/README.md, "room of its own for the team head"."""
    team_edge_hidden: int = 16
    """0: the team score reads z only (the paper's head); > 0: it adds a learned score of the
    pair's edge features, (g(e_ij) + g(e_ji)) / 2 with g an MLP of this hidden width, so the head
    sees the pair's current geometry without the encoder having to carry it. Chosen on
    validation: docs/results/levers/README.md, "the pair's edges in the team score"."""
    team_grad_scale: float = 0.1
    """s, the factor on the team loss's gradient into the shared encoder (the forward pass is
    unchanged: the head reads s * z + (1 - s) * stop_grad(z)); 1 = the full pull (the paper),
    0 = the head learns on z detached. Why: the team loss's pull on the encoder costs intent.
    Chosen on validation: docs/results/levers/README.md, "a part of the team loss's pull" and
    "the pair's edges in the team score". A stored run's boolean ``team_grad_to_encoder`` maps
    to 1 / 0 (``storedconfig``)."""
    team_decoder: TeamDecoderKind = "average-linkage"
    """Hard partition at inference: ``components`` = connected components of the graph
    {P_ij > team_threshold}; ``average-linkage`` = agglomerative clustering on 1 - P, cut at
    1 - team_threshold. Either way the number of teams is inferred. Average linkage joins two
    clusters only when their *mean* probability passes the threshold, so one stray pair does not
    chain two teams. Chosen on validation: docs/results/levers/README.md, "a moving average of
    the weights, the decoder". The Predictor's decode runs components first and UPGMA only
    inside non-clique components."""
    team_threshold: float = 0.5
    """Same-team probability threshold of the team decoder."""
    temporal_kernel: int = 3
    """STGCN causal temporal convolution kernel size (samples)."""
    gat_layers: int = 2
    """Stacked graph-attention layers of the GAT baseline."""

    # --- losses --------------------------------------------------------------------------------
    intent_loss_weight: float = 1.0
    """Weight of the intent cross-entropy."""
    team_loss_weight: float = 1.0
    """Weight of the class-balanced pairwise same-team BCE."""
    role_balance_weight: float = 0.1
    """Weight of the prototype-usage regulariser log K - H(mean_i alpha_i) (0 disables it; the
    paper names no such term)."""
    role_loss_weight: float = 1.0
    """Weight of an auxiliary role classification (0 = off: no role head, the paper's losses).
    A linear head on h predicts each agent's simulator role (``labels.ROLE_NAMES``) with
    cross-entropy over the labelled samples outside phase 1 (where the SSS and EPS roles fly the
    same formation slots); samples without a role label (-1) are skipped. Why: the role labels
    each agent's own behaviour, more supervision for the per-agent cues that tell SSS from EPS
    than one intent per team. Chosen on validation: docs/results/levers/README.md, "the
    auxiliary role loss"."""

    def __post_init__(self) -> None:
        for name in ("embed_dim", "memory_dim", "message_dim", "num_heads",
                     "num_prototypes", "window", "behaviour_window", "team_dim", "temporal_kernel",
                     "gat_layers"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise MrtgnError(f"must be a positive integer, got {value!r}", field=name)
        if isinstance(self.team_head_hidden, bool) or not isinstance(self.team_head_hidden, int) \
                or self.team_head_hidden < 0:
            raise MrtgnError(f"must be an integer >= 0, got {self.team_head_hidden!r}", field="team_head_hidden")
        if isinstance(self.team_edge_hidden, bool) or not isinstance(self.team_edge_hidden, int) \
                or self.team_edge_hidden < 0:
            raise MrtgnError(f"must be an integer >= 0, got {self.team_edge_hidden!r}", field="team_edge_hidden")
        if self.embed_dim % self.num_heads:
            raise MrtgnError(f"embed_dim {self.embed_dim} is not divisible by num_heads "
                             f"{self.num_heads}", field="embed_dim")
        if not 0.0 <= self.dropout < 1.0:
            raise MrtgnError(f"must be in [0, 1), got {self.dropout!r}", field="dropout")
        if not self.role_temperature > 0.0:
            raise MrtgnError(f"must be > 0, got {self.role_temperature!r}", field="role_temperature")
        if not 0.0 < self.team_threshold < 1.0:
            raise MrtgnError(f"must be in (0, 1), got {self.team_threshold!r}", field="team_threshold")
        if not 0.0 <= self.team_grad_scale <= 1.0:
            raise MrtgnError(f"must be in [0, 1], got {self.team_grad_scale!r}", field="team_grad_scale")
        for name in ("intent_loss_weight", "team_loss_weight", "role_balance_weight", "role_loss_weight"):
            if getattr(self, name) < 0.0:
                raise MrtgnError(f"must be >= 0, got {getattr(self, name)!r}", field=name)
        for name, allowed in _CHOICES.items():
            if getattr(self, name) not in allowed:
                raise MrtgnError(f"unknown value {getattr(self, name)!r} (allowed: "
                                 f"{', '.join(allowed)})", field=name)

    @property
    def head_dim(self) -> int:
        """d_k, the per-head query/key/value width."""
        return self.embed_dim // self.num_heads

    def replace(self, **changes: Any) -> "ModelConfig":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)
