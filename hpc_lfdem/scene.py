"""Scene: the run's input file (TOML), parsed and validated into frozen dataclasses.

Units (as LF-DEM): length a (small radius), force F0 (repulsion amplitude), rate
γ̇0 = F0/(6πη0a²), time 1/γ̇0, stress η0γ̇0 = F0/(6πa²). A physics block left out of the scene
is not computed at all. Every key is declared once in SCHEMA with its type, default and range;
anything else is an error that names the key and what is allowed.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from typing import Any

REQUIRED = object()
# LF-DEM's interaction range: a pair interacts while its reduced gap 2h/(a_i + a_j) is below
# lub_max_gap (our lubrication.cutoff), 0.5 by default; the repulsion is cut there too
DEFAULT_REACH = 0.5


class SceneError(ValueError):
    """Bad scene input; the message names the key and the allowed values."""


@dataclass(frozen=True)
class Key:
    kind: type
    default: Any
    lo: float | None = None          # allowed range, lo_open/hi_open say if the end is excluded
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    doc: str = ""

    def allowed(self) -> str:
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind is bool:
            return "true or false"
        lo = "-inf" if self.lo is None else repr(self.lo)
        hi = "inf" if self.hi is None else repr(self.hi)
        return f"{self.kind.__name__} in {'(' if self.lo_open or self.lo is None else '['}{lo}, " \
               f"{hi}{')' if self.hi_open or self.hi is None else ']'}"


SCHEMA: dict[str, dict[str, Key]] = {
    "particles": {
        "N": Key(int, 500, 2, 10_000_000, doc="number of particles"),
        "radius_ratio": Key(float, 1.4, 1.0, 4.0, doc="large/small radius"),
        "small_area_fraction": Key(float, 0.5, 0.0, 1.0, doc="share of φ carried by small ones"),
        "phi": Key(float, 0.76, 0.0, 0.9, lo_open=True, hi_open=True, doc="area fraction"),
        "seed": Key(int, 1, 0, 2**31 - 1, doc="random seed of the initial packing"),
        "init_file": Key(str, "", doc="run file (last snapshot) or .npz (position (N, 2), "
                         "radius (N,), optional box (2,)) to start from; N, φ, box must match"),
    },
    "box": {"aspect": Key(float, 1.0, 0.1, 10.0, doc="Ly / Lx")},
    "flow": {
        "mode": Key(str, "stress", choices=("stress", "rate")),
        "stress": Key(float, 100.0, 0.0, None, lo_open=True, doc="σ_xy target, η0γ̇0 units"),
        "shear_rate": Key(float, 1.0, 0.0, None, lo_open=True, doc="γ̇ in rate mode, γ̇0 units"),
    },
    "run": {
        "strain": Key(float, 2.0, 0.0, None, lo_open=True, doc="total strain"),
        "disp_max": Key(float, 2e-3, 0.0, 0.1, lo_open=True,
                        doc="largest non-affine (or sliding) displacement per step, in a"),
        "dt_max": Key(float, 1e4, 1e-8, None,
                      doc="longest step, in 1/γ̇0: bounds dt where a jammed packing comes to rest"),
        "dt_min": Key(float, 1e-12, 0.0, None,
                      doc="a step shorter than this stops the run as failed (an instability)"),
        "max_overlap": Key(float, 0.1, 0.0, 2.0, lo_open=True,
                           doc="an overlap beyond this (in a) stops the run as failed: "
                               "contact.kn too soft for the stress"),
        "jam_window": Key(int, 1000, 0, None,
                          doc="steps over which a stress-controlled run is judged jammed "
                              "(0: never)"),
        "jam_viscosity": Key(float, 1e6, 0.0, None, lo_open=True,
                             doc="jammed when σ Δt/Δγ over jam_window steps exceeds this "
                                 "(η0 units)"),
        "accuracy": Key(str, "default", choices=("fast", "default", "accurate"),
                        doc="preset of the keys it names in PRESETS (keys given explicitly "
                            "win): measured cost and error in README, 'Choosing accuracy'"),
        "integrator": Key(str, "euler", choices=("euler", "midpoint")),
        "scheme": Key(str, "explicit", choices=("explicit", "implicit"),
                      doc="'explicit': LF-DEM's (springs and repulsion at the step's start, dt "
                          "from every contact's slip); 'implicit': the stabilised variant "
                          "(springs and repulsion at the step's end, stick on reversal, dt "
                          "from sliding contacts only): docs/physics.md"),
        "snapshot_every": Key(float, 0.1, 0.0, None, lo_open=True, doc="strain between snapshots"),
        "land_snapshots": Key(bool, True,
                              doc="explicit scheme: a step that would pass a snapshot strain is "
                                  "shortened to end on it and followed by a step of length 0, "
                                  "as LF-DEM's configuration output (the snapshots' sliding "
                                  "share depends on it, docs/validation.md); the implicit "
                                  "scheme never lands (it chooses dt inside its solve)"),
        "land_every": Key(float, 0.0, 0.0, None,
                          doc="LF-DEM's data output (its time_interval_output_data): a step "
                              "that would pass a multiple of this strain, or a snapshot strain, "
                              "is shortened to end on it and followed by a step of length 0 "
                              "(the next dt then takes the slip at the current velocities); "
                              "0: the snapshots only (run.land_snapshots). docs/validation.md"),
        "timeseries_every": Key(int, 1, 1, None,
                                doc="steps between time-series rows under rate control (stress "
                                    "control records every step); the steps in between skip "
                                    "the stress sums"),
        "max_steps": Key(int, 0, 0, None, doc="stop after this many steps (0: no limit)"),
        "skin": Key(float, 0.15, 0.0, 2.0, lo_open=True, doc="neighbour-list skin, in a"),
        "progress_every": Key(float, 10.0, 0.0, None, doc="seconds between progress lines"),
        "checkpoint_strain": Key(float, 0.5, 0.0, None,
                                 doc="strain between checkpoints (RUN.h5.ckpt; 0: none by strain)"),
        "checkpoint_seconds": Key(float, 1800.0, 0.0, None,
                                  doc="wall-clock seconds between checkpoints (0: none by time)"),
    },
    "solver": {
        "options": Key(str, "", doc="PETSc options, e.g. '-ksp_type cg -pc_type icc'"),
    },
    "lubrication": {
        "model": Key(str, "tangential", choices=("none", "normal", "tangential")),
        "delta": Key(float, 1e-3, 0.0, 1.0, lo_open=True, doc="gap regularisation δ (ξ+δ)"),
        "cutoff": Key(float, 0.5, 0.0, 5.0, lo_open=True, doc="outer cutoff ξ_max"),
    },
    "contact": {
        "kn": Key(float, 1e4, 0.0, None, lo_open=True, doc="normal stiffness, F0/a"),
        "kt": Key(float, 0.0, 0.0, None, doc="tangential stiffness, F0/a (0: kn/2)"),
        "mu": Key(float, 1.0, 0.0, None, doc="Coulomb friction coefficient (0: frictionless)"),
        "relaxation_time": Key(float, 1e-3, 0.0, None,
                               doc="normal dashpot (LF-DEM's contact_relaxation_time): 4 kn τ "
                                   "in place of lubrication's 1/ξ; 0: lubrication's 1/δ"),
        "coulomb_limit": Key(str, "history", choices=("history", "step"),
                             doc="'history': the limit clips the stored histories after each "
                                 "step; 'step': also the tangential forces applied within the "
                                 "step (slower: docs/physics.md)"),
    },
    "repulsion": {
        "F0": Key(float, 1.0, 0.0, None, doc="amplitude, F0 units (1 defines the unit)"),
        "length": Key(float, 0.05, 0.0, None, lo_open=True, doc="decay length λ, in a"),
    },
}
OPTIONAL_BLOCKS = ("lubrication", "contact", "repulsion")
# run.accuracy presets: the values they give to keys the scene leaves out
PRESETS = {"fast": {"run.disp_max": 5e-3}, "default": {}, "accurate": {"run.disp_max": 5e-4}}

DEFAULT_SCENE = """\
# Built-in default scene: N=500, φ=0.76, σ=100 (LF-DEM's -s 100r), μ=1.
[particles]
N = 500
phi = 0.76
seed = 1
[box]
aspect = 1.0
[flow]
mode = "stress"
stress = 100.0
[run]
strain = 1.0
snapshot_every = 0.1
[lubrication]
model = "tangential"
[contact]
kn = 1e4
mu = 1.0
[repulsion]
F0 = 1.0
length = 0.05
"""


def _block_class(name: str):
    fields = [(k, spec.kind) for k, spec in SCHEMA[name].items()]
    return dataclasses.make_dataclass(name.capitalize(), fields, frozen=True)


BLOCKS = {name: _block_class(name) for name in SCHEMA}


@dataclass(frozen=True)
class Scene:
    """A validated scene. Optional physics blocks are None when the scene leaves them out."""
    particles: Any
    box: Any
    flow: Any
    run: Any
    solver: Any
    lubrication: Any
    contact: Any
    repulsion: Any
    text: str

    def flat(self) -> dict[str, Any]:
        """Every resolved key as 'block.key' -> value (absent blocks omitted)."""
        out = {}
        for name in SCHEMA:
            blk = getattr(self, name)
            if blk is not None:
                for k, v in dataclasses.asdict(blk).items():
                    out[f"{name}.{k}"] = v
        return out

    def box_lengths(self) -> tuple[float, float]:
        """Lx, Ly from N, φ, the radius ratio and the area split (box area = Σ π a²/φ)."""
        p = self.particles
        area = particle_area(p.N, p.radius_ratio, p.small_area_fraction) / p.phi
        lx = math.sqrt(area / self.box.aspect)
        return lx, area / lx


def species_counts(n: int, ratio: float, small_share: float) -> tuple[int, int]:
    """Numbers of small and large particles giving the requested split of particle area."""
    if small_share >= 1.0:
        return n, 0
    # n_s / n_l = (share / (1-share)) * ratio²  (equal area fractions: n_s = ratio² n_l)
    w = small_share * ratio**2 / (small_share * ratio**2 + (1.0 - small_share))
    n_small = int(round(n * w))
    return n_small, n - n_small


def particle_area(n: int, ratio: float, small_share: float) -> float:
    ns, nl = species_counts(n, ratio, small_share)
    return math.pi * (ns + nl * ratio**2)


def _check(block: str, key: str, spec: Key, value: Any) -> Any:
    where = f"{block}.{key}"
    if spec.kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, spec.kind) or (isinstance(value, bool) and spec.kind is not bool):
        raise SceneError(f"{where} = {value!r}: expected {spec.allowed()}")
    if spec.choices and value not in spec.choices:
        raise SceneError(f"{where} = {value!r}: expected {spec.allowed()}")
    if spec.kind in (int, float):
        if isinstance(value, float) and not math.isfinite(value):
            raise SceneError(f"{where} = {value!r}: expected {spec.allowed()}")
        bad_lo = spec.lo is not None and (value < spec.lo or (spec.lo_open and value == spec.lo))
        bad_hi = spec.hi is not None and (value > spec.hi or (spec.hi_open and value == spec.hi))
        if bad_lo or bad_hi:
            raise SceneError(f"{where} = {value!r}: out of range, expected {spec.allowed()}")
    return value


def parse_value(text: str) -> Any:
    """A --set value: TOML syntax (1e3, "euler", true), bare words taken as strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def load(text: str | None = None, overrides: list[str] | None = None) -> Scene:
    """Parse and validate a scene (TOML text; None for the built-in default).
    `overrides` are 'block.key=value' strings applied on top, validated the same way."""
    text = DEFAULT_SCENE if text is None else text
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"scene is not valid TOML: {exc}") from None
    for item in overrides or []:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise SceneError(f"--set {item!r}: expected block.key=value")
        path, value = item.split("=", 1)
        block, key = path.strip().split(".", 1)
        if block not in SCHEMA:
            raise SceneError(f"--set {item!r}: unknown block {block!r}; "
                             f"blocks: {', '.join(SCHEMA)}")
        raw.setdefault(block, {})[key.strip()] = parse_value(value.strip())
    for block in raw:
        if block not in SCHEMA:
            raise SceneError(f"unknown block [{block}]; allowed: {', '.join(SCHEMA)}")
        if not isinstance(raw[block], dict):
            raise SceneError(f"[{block}] must be a table")
    blocks = {}
    for name, keys in SCHEMA.items():
        given = raw.get(name)
        if given is None and name in OPTIONAL_BLOCKS:
            blocks[name] = None
            continue
        given = given or {}
        for k in given:
            if k not in keys:
                raise SceneError(f"unknown key {name}.{k}; allowed: {', '.join(keys)}")
        values = {}
        preset = PRESETS.get((raw.get("run") or {}).get("accuracy", "default"), {})
        for k, spec in keys.items():
            if k not in given and spec.default is REQUIRED:
                raise SceneError(f"missing {name}.{k}: expected {spec.allowed()}")
            default = preset.get(f"{name}.{k}", spec.default)
            values[k] = _check(name, k, spec, given.get(k, default))
        blocks[name] = BLOCKS[name](**values)
    if blocks["lubrication"] is not None and blocks["lubrication"].model == "none":
        blocks["lubrication"] = None
    scene = Scene(text=_dump(raw), **blocks)
    _check_consistency(scene)
    return scene


def _check_consistency(scene: Scene) -> None:
    p = scene.particles
    ns, nl = species_counts(p.N, p.radius_ratio, p.small_area_fraction)
    if min(ns, nl) == 0 and 0.0 < p.small_area_fraction < 1.0:
        raise SceneError(f"particles.N = {p.N}: too few for two species at "
                         f"small_area_fraction = {p.small_area_fraction}")
    lub = scene.lubrication
    if lub is not None and lub.model == "tangential" and lub.cutoff + lub.delta >= 1.0:
        # the tangential functions go as log(1/(ξ+δ)): past ξ+δ = 1 they change sign and the
        # pair's dissipation turns negative (LF-DEM refuses such a cutoff too)
        raise SceneError(f"lubrication.cutoff = {lub.cutoff}: with model = 'tangential' it "
                         f"must be below 1 - lubrication.delta = {1.0 - lub.delta:g}, so that "
                         "log(1/(ξ+δ)) stays positive")
    if scene.run.dt_min >= scene.run.dt_max:
        raise SceneError(f"run.dt_min = {scene.run.dt_min} must be below run.dt_max = "
                         f"{scene.run.dt_max}")
    rep = scene.repulsion
    if rep is not None and math.exp(-repulsion_reach(scene) / rep.length) > 0.01:
        raise SceneError(f"repulsion.length = {rep.length}: the repulsion is cut at a reduced "
                         f"gap of {repulsion_reach(scene)} (the lubrication cutoff, as "
                         "LF-DEM's interaction range), where it would still be above 1 % of "
                         "its contact value; use a length of at most "
                         f"{repulsion_reach(scene) / math.log(100):.3g}")
    con = scene.contact
    if con is not None and con.coulomb_limit == "step" and scene.run.scheme != "implicit":
        raise SceneError("contact.coulomb_limit = 'step' needs run.scheme = 'implicit' (with "
                         "the explicit scheme the applied tangential forces are the clipped "
                         "histories, always within the limit)")
    if scene.run.land_every > 0 and scene.run.scheme != "explicit":
        raise SceneError("run.land_every needs run.scheme = 'explicit' (LF-DEM's protocol; the "
                         "implicit scheme chooses dt inside its solve)")
    lx, ly = scene.box_lengths()
    reach = interaction_range(scene) + scene.run.skin
    if min(lx, ly) < 2.0 * reach + 1e-9:
        need = 2.0 * reach
        raise SceneError(f"particles.N = {p.N}: box {lx:.2f} x {ly:.2f} is smaller than twice the "
                         f"interaction range plus skin ({need:.2f}); increase N or change "
                         "box.aspect")


def warnings(scene: Scene) -> list[str]:
    """What a scene leaves out that a user may not mean to: no pair term at all, or nothing
    that stops particles from passing through one another."""
    out = []
    if scene.lubrication is None and scene.contact is None and scene.repulsion is None:
        out.append("the scene has no [lubrication], [contact] or [repulsion] block: the "
                   "particles do not interact and move with the flow")
    elif scene.contact is None:
        out.append("the scene has no [contact] block: only the regularised lubrication and the "
                   "repulsion (finite at overlap) keep particles apart, so they can overlap "
                   "without limit (the run file's max_overlap shows how far)")
    return out


def repulsion_reach(scene: Scene) -> float:
    """Reduced gap 2h/(a_i + a_j) at which the repulsion is cut: LF-DEM's interaction range,
    the lubrication cutoff, or 0.5 without lubrication."""
    return scene.lubrication.cutoff if scene.lubrication is not None else DEFAULT_REACH


def interaction_range(scene: Scene) -> float:
    """Largest centre distance at which any enabled pair term acts (the lubrication cutoff,
    and the repulsion's reach), plus the contact distance, for two large particles."""
    amax = scene.particles.radius_ratio
    gap = 0.0
    if scene.lubrication is not None:
        gap = max(gap, scene.lubrication.cutoff * amax)   # ξ = 2h/(ai+aj) < cutoff
    if scene.repulsion is not None:
        gap = max(gap, repulsion_reach(scene) * amax)
    return 2.0 * amax + gap


def _dump(raw: dict[str, dict[str, Any]]) -> str:
    lines = []
    for block, keys in raw.items():
        lines.append(f"[{block}]")
        for k, v in keys.items():
            lines.append(f"{k} = {_toml(v)}")
    return "\n".join(lines) + "\n"


def _toml(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(v)
