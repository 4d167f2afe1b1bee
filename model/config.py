"""``ModelConfig``: every architecture hyper-parameter and design switch of the model stage.

Defaults are the paper's hyper-parameter table (embedding and memory dimension 32, 4 attention
heads, dropout 0.3, K = 8 role prototypes, temporal window 20). Ablations of MR-TGN are the four
``use_*`` switches; the registry (``model/registry.py``) forces the switches that a baseline does
not have (e.g. ``gat`` has no node memory), so a resolved config always tells the truth about
the model it built.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

from mrtgn.errors import MrtgnError
from mrtgn.labels import INTENT_NAMES

FuseKind = Literal["concat", "sum", "gate"]
EdgeEncoderKind = Literal["linear", "mlp"]
SimilarityKind = Literal["cosine", "dot"]
TeamScoreKind = Literal["distance", "bilinear"]
TeamDecoderKind = Literal["components", "average-linkage"]
IntentPoolingKind = Literal["soft", "teacher", "mix"]
BehaviourDescriptorKind = Literal["mean-diff", "mean-abs-diff", "both"]
InputFeaturesKind = Literal["paper", "invariant"]
TeamPoolStatsKind = Literal["mean", "mean-std"]
IntentInputKind = Literal["team", "agent-and-team", "agent"]
RoleHeadKind = Literal["linear", "mlp"]

_CHOICES: dict[str, tuple[str, ...]] = {
    "fuse": ("concat", "sum", "gate"),
    "edge_encoder": ("linear", "mlp"),
    "role_similarity": ("cosine", "dot"),
    "team_score": ("distance", "bilinear"),
    "team_decoder": ("components", "average-linkage"),
    "intent_pooling": ("soft", "teacher", "mix"),
    "behaviour_descriptor": ("mean-diff", "mean-abs-diff", "both"),
    "input_features": ("paper", "invariant"),
    "team_pool_stats": ("mean", "mean-std"),
    "intent_input": ("team", "agent-and-team", "agent"),
    "role_head": ("linear", "mlp"),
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
    edge_embed_dim: int = 32
    """Width of the learned edge encoding g_ij = f_e(e_ij) (used when ``edge_encoder = "mlp"``;
    with ``"linear"`` f_e is folded into the key/value maps)."""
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
    (11) features as the paper defines them; ``invariant`` (default) = features that do not
    identify a scenario (no absolute x, y, heading or horizontal velocity; edges in the
    observing agent's frame, log-compressed distances, sin/cos heading differences; 6 node / 11
    edge features), normalised with statistics fitted on the run's training split. Measured on
    the validation split (docs/results/levers): best-epoch IP 87.2 +- 2.4 % against 83.2 +- 4.1 %
    with the paper's features (MR-TGN, 6 epochs, 3 seeds)."""
    edge_encoder: EdgeEncoderKind = "linear"
    """f_e: ``linear`` (g = W_e e + b, folded into W_K and W_V so no (B, N, N, d) tensor is
    built: the fast default) or ``mlp`` (two ReLU layers, materialised)."""
    activity_window: int = 0
    """W of the activity statistics (``parts.ActivityWindow``): each agent's node input gets the
    mean and standard deviation of its node features over its observed samples of the last W
    (so the encoder reads 3x the node features); 0 = off (the paper's input)."""
    behaviour_window: int = 20
    """L, the behavioural observation horizon of the role module, in samples (the paper does not
    give L; the temporal window length is used)."""
    behaviour_descriptor: BehaviourDescriptorKind = "mean-diff"
    """Pool(Delta X): ``mean-diff`` = mean of the consecutive differences (the paper's
    definition), ``mean-abs-diff`` = mean of their absolute values (sign-free activity), ``both``
    concatenates the two."""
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
    the team head can carve its own team space out of z instead of bending z towards it.
    Measured (docs/results/levers, round 21; MR-TGN, seeds 0-2, 6 epochs): 32 against 0 on the
    default validation split best-epoch IP 89.3 +- 2.5 % against 88.1 +- 2.4, calibrated
    same-team pair F1 0.969 against 0.924 (TA at 0.5: 96.2 against 90.8); on the 40-scenario
    second validation set IP 94.6 +- 0.7 against 93.9 +- 1.2, pair F1 0.916 against 0.895.
    Default 32 since 2026-12-20; every run before it had 0."""
    team_edge_hidden: int = 16
    """0: the team score reads z only (the paper's head); > 0: it adds a learned score of the
    pair's edge features, (g(e_ij) + g(e_ji)) / 2 with g an MLP of this hidden width, so the
    head sees the pair's current geometry (distance, relative velocity) directly and needs less
    of it carried through the shared encoder (see ``team_grad_scale``). Measured with
    ``team_grad_scale = 0.1`` (docs/results/levers, round 25; MR-TGN, seeds 0-2, 6 epochs):
    16 against 0, calibrated same-team pair F1 0.987 against 0.919 on the default validation
    split and 0.978 against 0.851 on the second validation set, IP level (92.4 +- 1.3 against
    92.9 +- 1.2; 95.7 +- 0.4 against 95.4 +- 0.1). Default 16 since 2026-12-20 16:05 UTC."""
    team_grad_scale: float = 0.1
    """s, the factor on the team loss's gradient into the shared encoder (the forward pass is
    unchanged: the head reads s * z + (1 - s) * stop_grad(z)); 1 = the full pull, 0 = the head
    learns on z detached (what the intent and role losses made of it). Why: the team loss's pull
    on the encoder costs intent (rounds 20-21; the ablation without a team head scored above the
    full model, and reading the intent from h_i alone *with* the team loss did not recover
    that). Measured: s = 0 (round 21, then the switch ``team_grad_to_encoder = false``, which
    stored runs still carry) best-epoch IP on the default validation split 92.4 +- 0.8 % against
    89.3 +- 2.5, level on the second set with worse teams (pair F1 0.850 against 0.916); rounds
    23-25: s = 0.1 against 1, best-epoch IP on the default
    validation split 92.9 +- 1.2 % against 89.3 +- 2.5 and 95.4 +- 0.1 against 94.6 +- 0.7 on
    the second set, but worse teams (pair F1 0.919 / 0.851 against 0.969 / 0.916) until the team
    score reads the edge features (``team_edge_hidden``): both together IP 92.4 +- 1.3 / 95.7 +-
    0.4, pair F1 0.987 / 0.978. s = 0.3 was below both ends. Default 0.1 since 2026-12-20 (every
    run before had 1)."""
    team_decoder: TeamDecoderKind = "average-linkage"
    """Hard partition at inference: ``components`` = connected components of the graph
    {P_ij > team_threshold}; ``average-linkage`` = agglomerative clustering on 1 - P, cut at
    1 - team_threshold. Either way the number of teams is inferred. Average linkage is the
    default because one stray pair above the threshold chains two teams under components (and
    the merged team then gets one intent), while average linkage joins two clusters only when
    their *mean* probability passes it. Measured (docs/results/levers, round 14; MR-TGN, 3 seeds,
    6 epochs, each decoder at its own threshold calibrated on validation): same-team pair F1 on
    the second validation set 0.902 against 0.864 (with ``ema_decay`` 0.99), 0.853 against 0.820
    (without), IP unchanged (94.3 against 94.4 %). Cost: the Predictor's decode runs
    components first and UPGMA only inside non-clique components (``decode``)."""
    team_threshold: float = 0.5
    """Same-team probability threshold of the team decoder."""
    intent_pooling: IntentPoolingKind = "soft"
    """Team pooling used for the intent head while training: ``soft`` u_i = sum_j P_ij h_j /
    sum_j P_ij with the predicted P; ``teacher`` with the true same-team matrix; ``mix`` the mean
    of the two. In eval mode the forward pass always pools with the predicted P."""
    team_pool_stats: TeamPoolStatsKind = "mean"
    """What the intent head reads from a team: ``mean`` u_i = the (weighted) mean of the members'
    h (the paper's pooling), or ``mean-std`` [mean || std], the per-dimension standard deviation
    of h over the team beside its mean. A mean hides how *different* the members are, and the
    missions differ there: in SSS the decoy weaves and the flankers leave the striker, in EPS
    the escorts fly in step with the penetrator (within-team speed spread, phase 2: 8-10 m/s
    SSS against 14-21 m/s EPS on the default dataset). Measured on validation (MR-TGN, seed 0,
    6 epochs; docs/results/levers): best-epoch IP 83.3 % against 87.8 % with ``mean``, so the
    default stays ``mean``."""
    intent_input: IntentInputKind = "team"
    """What the intent head reads, with a team head: ``team`` = the team pool u_i alone (the
    paper: each predicted team gets f_intent(u_T)); ``agent-and-team`` = [h_i || u_i], each
    member's own embedding beside its team's pool, and the team's intent is the mean of its
    members' posteriors, p_T = mean_{i in T} softmax(f_intent([h_i || u_T])), so a team still
    gets one intent; ``agent`` = h_i alone, each agent its own intent (the team head still
    trains the shared encoder and gives the partition, but the intent does not read it, so the
    members of a predicted team may disagree: not the paper's sequential decoder).

    Why ask: a team pool that holds a wrongly merged agent (or misses one) is all the paper's
    head sees, while the agent's own behaviour keeps evidence that pooling averages away; the
    ablation without a team head, which reads h_i alone, scored IP above the full model
    (docs/results/no-pool-grad-6epochs-mrtgn-tgn). Measured on validation (MR-TGN, seeds 0-2,
    6 epochs; docs/results/levers): ``agent-and-team`` (round 19) best-epoch IP 86.7 +- 3.8 %
    against 88.1 +- 2.4 with ``team``, on the 40-scenario second validation set 93.7 +- 1.2
    against 93.9 +- 1.2; ``agent`` (round 20) 85.8 +- 2.3 and 90.8 +- 2.7. Neither gains, so the
    default stays ``team``."""
    pool_grad_to_team: bool = False
    """Let the intent loss back-propagate into the team head through the soft pooling weights.
    Off (the weights are detached in the pool; the team head learns from the team loss alone):
    with it on, the intent loss can move P_ij towards whatever pooling helps the intent of the
    moment, e.g. pooling an SSS team with its EPS look-alikes, which the team loss then has to
    undo. Measured on validation (MR-TGN, seeds 0-2, 6 epochs; docs/results/levers, round 18):
    best-epoch IP 89.9 +- 1.8 % against 86.6 +- 1.6 %; on the 40-scenario second validation set
    IP 95.0 +- 0.7 against 94.3 +- 0.0, EPS recall 83 against 73 %, phase-3 IP 97.6 against
    96.1, same-team pair F1 0.912 against 0.911. ``true`` is what every run before 2026-12-17
    trained with."""
    temporal_kernel: int = 3
    """STGCN causal temporal convolution kernel size (samples)."""
    gat_layers: int = 2
    """Stacked graph-attention layers of the GAT baseline."""

    # --- losses --------------------------------------------------------------------------------
    intent_loss_weight: float = 1.0
    """Weight of the intent cross-entropy."""
    ambiguous_phase1_intents: tuple[str, ...] = ()
    """Intents that phase 1 cannot tell apart *by design*, trained with a set-valued target there:
    for a labelled phase-1 sample whose intent is in the set, the intent loss is
    -log sum_{k in set} p_k instead of -log p_label. () = off (plain cross-entropy everywhere).

    Why: in the default dataset SSS and EPS teams fly the same formation and ingress in phase 1,
    so their phase-1 labels are a coin flip given everything observable. Plain cross-entropy
    still rewards a confident call there, and the only way to make one on the training split
    is to recognise the team itself (its cruise altitude, speed, formation spacing): the model
    learns that lookup, keeps it for the whole mission, and carries a coin-flip decision into
    phases 2 and 3 on unseen scenarios (validation predictions are constant per team from
    phase 1 on). The set target leaves the phase-1 split between the set's members free, so
    nothing rewards the lookup; scoring is unchanged (the true label in every phase). Needs
    phase labels (samples with phase -1 keep the plain loss)."""
    team_loss_weight: float = 1.0
    """Weight of the class-balanced pairwise same-team BCE."""
    role_balance_weight: float = 0.1
    """Weight of the prototype-usage regulariser log K - H(mean_i alpha_i) (0 disables it)."""
    role_loss_weight: float = 1.0
    """Weight of an auxiliary role classification (0 = off: no role head, the paper's losses).
    A linear head on h predicts each agent's simulator role (striker, flanker, decoy,
    penetrator, escort, ...; ``labels.ROLE_NAMES``) with cross-entropy over the labelled
    samples outside phase 1. Why: the team intent is one label per team, while the role is a
    label of each agent's *own* behaviour (weaving decoy, orbiting escort, flankers leaving the
    striker): 4x the supervision for the per-agent cues that tell SSS from EPS, which 38 + 36
    training teams do not teach through the intent alone. Phase 1 is left out because there
    the SSS and EPS roles fly the same formation slots. Samples without a role label (-1, e.g.
    the published dataset) are skipped.

    Measured (docs/results/levers, rounds 11-12; MR-TGN, 3 seeds, 6 epochs): on a second
    validation set of 40 unseen scenarios (16 SSS, 18 EPS teams) IP 90.9 +- 1.2 % against
    86.6 +- 1.6 % without, higher on every seed, SSS recall 45 % against 14 %; weight 2 gave
    91.5 +- 4.9 % with worse teams (pair F1 0.80 against 0.85), 0.5 gave 83.7 %. Default 1."""
    role_head: RoleHeadKind = "linear"
    """The auxiliary role head (with ``role_loss_weight`` > 0): ``linear`` (one linear map of h)
    or ``mlp`` (Linear-ReLU-Linear, hidden width ``embed_dim``), which gives the role task a
    projection of its own so it needs to shape h less, and through it the shared encoder z that
    the team head reads."""

    def __post_init__(self) -> None:
        for name in ("embed_dim", "memory_dim", "message_dim", "edge_embed_dim", "num_heads",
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
        if isinstance(self.activity_window, bool) or not isinstance(self.activity_window, int) \
                or self.activity_window < 0:
            raise MrtgnError(f"must be an integer >= 0, got {self.activity_window!r}", field="activity_window")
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
        # a list (from JSON or Python) becomes the tuple a config file gives, so configs compare equal
        object.__setattr__(self, "ambiguous_phase1_intents", tuple(self.ambiguous_phase1_intents))
        unknown = [k for k in self.ambiguous_phase1_intents if k not in INTENT_NAMES]
        if unknown or len(set(self.ambiguous_phase1_intents)) == 1:
            raise MrtgnError(f"must be () or two or more of {', '.join(INTENT_NAMES)}, got "
                             f"{list(self.ambiguous_phase1_intents)}", field="ambiguous_phase1_intents")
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
