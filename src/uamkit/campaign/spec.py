"""A campaign's specification (``SPEC.toml``): what to vary, in which conditions, how often.

::

    [campaign]
    family = "drawer"          # a shipped family (drawer, cabinet, lightbulb), or:
    # scenario = "my_task.toml"  # a scenario made a family by a [vary] table (here or in it)
    trials = 200
    mode = "fly"               # "plan": planning only; "fly": plan, then fly in the closed loop
    seed = 0                   # with the trial number, it draws every trial's instance and noise
    redraw_out_of_reach = true # an instance whose failed step's goal no goal state reaches
                               # (uamkit.planning.reach) is drawn again, counted per trial

    [conditions]               # the closed loop's conditions (mode "fly")
    preset = "paper"           # the disturbance preset: ideal, paper, moderate, turbulent, severe (uamkit.sim.disturbances)
    noise = true               # the world's noise, a seed of its own per trial; false: none
    delay_s = 0.02             # or { uniform = [0.01, 0.03] } (whole milliseconds) / { choice = [...] }
    allocator = "downwash"
    replan_hz = 5.0            # replanning in flight, and the other replan_* as [sim] has them

    [vary]                     # with scenario: distributions over its fields (see uamkit.campaign.vary)
    "steps.open the drawer.value" = { uniform = [0.2, 0.3] }

A spec can be given as a family's name alone (``uamkit campaign drawer``): 200 trials, flown,
seed 0, the paper's conditions.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from uamkit.campaign.families import FAMILIES, Instance, family, first_sensible
from uamkit.campaign.scene_edit import Raw, absolute_paths
from uamkit.campaign.vary import Dist, apply, parse_vary
from uamkit.errors import ParameterError, ScenarioError
from uamkit.scenario import parse_scenario, scenario_path
from uamkit.sim.config import ReplanSettings, SimConfig
from uamkit.sim.disturbances import PRESETS
from uamkit.tasks.actions import TableReader
from uamkit.tasks.runner import check_task, robot_platform
from uamkit.typed_config import Key, Keys, check_settings, read_setting, setting, settings_of

MODES = ("plan", "fly")
CAMPAIGN, CONDITIONS = "[campaign]", "[conditions]"


@dataclass(frozen=True)
class CampaignSettings:
    """The ``[campaign]`` table's settings besides ``family`` or ``scenario`` (one of which
    names what is drawn) and ``name``."""

    trials: int = setting(200, "trials to run", low=1, group=CAMPAIGN)
    mode: str = setting("fly", "plan each trial, or plan and fly it", choices=MODES, group=CAMPAIGN)
    seed: int = setting(
        0, "the campaign's seed: every trial's draw follows from it", low=0, group=CAMPAIGN
    )
    obstacles: int = setting(
        0, "extra boxes in each instance of a family (families only)", low=0, group=CAMPAIGN
    )
    redraw_out_of_reach: bool = setting(
        True,
        "draw a trial's instance again where the planner answers 'out of reach'",
        group=CAMPAIGN,
    )

    def __post_init__(self) -> None:
        check_settings(self)


@dataclass(frozen=True)
class ConditionSettings(ReplanSettings):
    """The ``[conditions]`` table's settings besides ``delay_s`` and ``allocator`` (which are
    ``[sim]``'s, a delay also a distribution); replanning in flight's as ``[sim]`` has them."""

    preset: str = setting(
        "paper", "the disturbance preset (`[sim] preset`)", choices=tuple(PRESETS), group=CONDITIONS
    )
    noise: bool = setting(
        True, "the world's noise, a seed of its own per trial (false: none)", group=CONDITIONS
    )

    def __post_init__(self) -> None:
        check_settings(self)


@dataclass(frozen=True)
class Conditions:
    """The closed loop's conditions of every trial."""

    noise: bool = True
    delay_s: float | Dist | None = None  # None: the preset's
    allocator: str = SimConfig.allocator
    preset: str = "paper"
    replan: tuple[tuple[str, float], ...] = ()  # the replan_* settings given (the rest [sim]'s)

    def draw(self, rng: np.random.Generator) -> dict[str, Any]:
        """This trial's settings: the disturbance preset, the delay (whole milliseconds), the
        allocator, whether there is noise, and the replanning settings given."""
        delay = self.delay_s.draw(rng) if isinstance(self.delay_s, Dist) else self.delay_s
        return {
            "preset": self.preset,
            "delay_s": None if delay is None else round(float(delay), 3),
            "allocator": self.allocator,
            "noise": self.noise,
            **dict(self.replan),
        }


@dataclass(frozen=True, eq=False)
class CampaignSpec:
    """A validated campaign specification."""

    name: str
    trials: int
    mode: str
    seed: int
    conditions: Conditions
    family: str | None = None
    obstacles: int = 0  # extra boxes in each instance of a family
    base: Raw | None = None  # the scenario made a family (paths absolute)
    vary: tuple[Dist, ...] = ()
    doc: dict[str, Any] = field(default_factory=dict)  # the spec as given, for workers
    redraw_out_of_reach: bool = True

    @property
    def fingerprint(self) -> str:
        """A digest of everything that decides the trials (not their number)."""
        d = {k: v for k, v in self.doc.items() if k != "trials"}
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]

    def instance(self, trial: int, skip: int = 0) -> tuple[Instance, dict[str, Any], int]:
        """Trial ``trial``'s instance, its conditions and its noise seed (all from the
        campaign's seed and the trial number); ``skip``: after that many instances drawn
        before it (each out of reach, see :mod:`uamkit.campaign.trial`)."""
        rng = np.random.default_rng([self.seed, trial])
        for _ in range(skip + 1):
            if self.family is not None:
                inst = family(self.family).sample(rng, self.obstacles)
            else:
                inst = _vary_instance(self.base or {}, self.vary, rng)
        conditions = self.conditions.draw(rng)
        noise_seed = int(np.random.SeedSequence([self.seed, trial, 1]).generate_state(1)[0] >> 1)
        return inst, conditions, noise_seed


def _vary_instance(base: Raw, dists: tuple[Dist, ...], rng: np.random.Generator) -> Instance:
    return first_sensible(lambda: apply(base, dists, rng), f"scenario '{base.get('name')}'")


def _fail(source: str, where: str, message: str) -> ScenarioError:
    """The error naming ``where`` in the campaign file ``source`` (as the scenario parser's)."""
    return TableReader(source).fail(where, message)


SPEC_KEYS = Keys(
    "(a campaign file's top level)",
    "A campaign file's tables.",
    (
        Key("campaign", "a table", "what is drawn and how often (`[campaign]`)", required=True),
        Key(
            "conditions", "a table", "the closed loop's conditions (`[conditions]`)", "the paper's"
        ),
        Key("vary", "a table", "with `scenario`: distributions over its fields (`[vary]`)", "none"),
    ),
    file="campaign",
)
CAMPAIGN_KEYS = Keys(
    "[campaign]",
    "What is drawn (exactly one of `family`, `scenario`) and how.",
    (
        Key("family", ", ".join(FAMILIES), "a shipped family of instances"),
        Key("scenario", "a file path or a shipped name", "a scenario made a family by `[vary]`"),
        Key("name", "a string", "the campaign's name in its results", "the family's or scenario's"),
    ),
    file="campaign",
    settings=CampaignSettings,
)
CONDITIONS_KEYS = Keys(
    "[conditions]",
    "The closed loop's conditions of a flown campaign.",
    (
        Key("world", "as `preset`", "the old name of `preset`, read as it (one of the two)"),
        Key(
            "delay_s",
            "a number >= 0 (s), or { uniform = [lo, hi] } / { choice = [...] }",
            "the remote PC's delay, fixed or drawn per trial (whole milliseconds)",
            "the preset's",
        ),
        Key("allocator", "as `[sim] allocator`", "the control allocation", "the preset's"),
    ),
    file="campaign",
    settings=ConditionSettings,
)


def _setting(cls: Any, t: dict[str, Any], key: str, table: str, source: str) -> Any:
    """``table.KEY`` of ``t``, a setting of ``cls``, checked as it defines (default: its
    default)."""
    if key not in t:
        return settings_of(cls)[key][0].default
    try:
        return read_setting(cls, key, t[key], f"{table}.{key}")
    except ParameterError as exc:
        raise _fail(source, exc.field, f"expected {exc.expected}, got {exc.value!r}") from None


def _conditions(t: Any, source: str) -> Conditions:
    if not isinstance(t, dict):
        raise _fail(source, "conditions", f"expected a table, got {t!r}")
    TableReader(source).keys(t, "conditions", CONDITIONS_KEYS)
    if "preset" in t and "world" in t:
        raise _fail(source, "conditions.world", "the old name of 'preset': give one of the two")
    if "world" in t:  # the old name, read as it, named as the file has it
        try:
            read_setting(ConditionSettings, "preset", t["world"], "conditions.world")
        except ParameterError as exc:
            raise _fail(source, exc.field, f"expected {exc.expected}, got {exc.value!r}") from None
        t = {**{k: v for k, v in t.items() if k != "world"}, "preset": t["world"]}
    preset = _setting(ConditionSettings, t, "preset", "conditions", source)
    noise = _setting(ConditionSettings, t, "noise", "conditions", source)
    allocator = _setting(SimConfig, t, "allocator", "conditions", source)
    replan = tuple(
        (f.name, _setting(ConditionSettings, t, f.name, "conditions", source))
        for f in dataclasses.fields(ReplanSettings)
        if f.name in t
    )
    return dataclasses.replace(_delay(t, source, noise, allocator, preset), replan=replan)


def _delay(t: dict[str, Any], source: str, noise: bool, allocator: str, preset: str) -> Conditions:
    """The conditions with ``[conditions] delay_s`` (fixed, drawn or the preset's)."""
    delay = t.get("delay_s")
    if delay is None:
        return Conditions(noise, None, allocator, preset)
    if isinstance(delay, dict):
        d = parse_vary({"conditions": {"delay_s": 0.02}}, {"conditions.delay_s": delay}, source)[0]
        lows = [d.args[0]] if d.kind != "choice" else list(d.args)
        if any(not isinstance(x, int | float) or x < 0 for x in lows):
            raise _fail(source, "conditions.delay_s", "delays must be >= 0 s")
        return Conditions(noise, d, allocator, preset)
    return Conditions(
        noise, _setting(SimConfig, t, "delay_s", "conditions", source), allocator, preset
    )


def _common(doc: dict[str, Any], c: dict[str, Any], source: str) -> dict[str, Any]:
    """What a family's and a scenario's campaign share: trials, mode, seed, conditions and
    whether instances out of reach are drawn again."""
    keys = ("mode", "redraw_out_of_reach", "trials", "seed")
    common = {k: _setting(CampaignSettings, c, k, "campaign", source) for k in keys}
    return common | {"conditions": _conditions(doc.get("conditions", {}), source)}


def spec_from_doc(
    doc: dict[str, Any], source: str = "<campaign>", base_dir: Path | None = None
) -> CampaignSpec:
    """Validate a campaign specification given as a parsed TOML table."""
    TableReader(source).keys(doc, "(top level)", SPEC_KEYS)
    c = doc["campaign"]
    if not isinstance(c, dict):
        raise _fail(source, "campaign", f"expected a table, got {c!r}")
    TableReader(source).keys(c, "campaign", CAMPAIGN_KEYS)
    if ("family" in c) == ("scenario" in c):
        raise _fail(
            source,
            "campaign",
            "give exactly one of 'family' (a shipped family) or 'scenario' (a file)",
        )
    common = _common(doc, c, source)
    if "family" in c:
        if c["family"] not in FAMILIES:
            raise _fail(
                source,
                "campaign.family",
                f"unknown family {c['family']!r}; families are: {', '.join(FAMILIES)}",
            )
        if "vary" in doc:
            raise _fail(
                source, "vary", "a family varies its own ranges; [vary] goes with 'scenario'"
            )
        name = str(c.get("name", c["family"]))
        obstacles = _setting(CampaignSettings, c, "obstacles", "campaign", source)
        return CampaignSpec(
            name,
            family=c["family"],
            obstacles=obstacles,
            doc=doc,
            **common,
        )
    if "obstacles" in c:
        raise _fail(
            source, "campaign.obstacles", "extra obstacles go with 'family'; a scenario has its own"
        )
    base, vary = _scenario_family(doc, c["scenario"], source, base_dir)
    name = str(c.get("name", base.get("name", "campaign")))
    resolved = {
        **doc,
        "campaign": {**c, "scenario": str(scenario_path_of(c["scenario"], base_dir))},
    }
    return CampaignSpec(name, base=base, vary=vary, doc=resolved, **common)


def scenario_path_of(value: Any, base_dir: Path | None) -> Path:
    if not isinstance(value, str) or not value:
        raise ScenarioError(f"campaign.scenario: expected a file path, got {value!r}")
    p = Path(value)
    if not p.is_absolute() and base_dir is not None and (base_dir / p).is_file():
        p = base_dir / p
    return scenario_path(p).resolve()


def _scenario_family(
    doc: dict[str, Any], value: Any, source: str, base_dir: Path | None
) -> tuple[Raw, tuple[Dist, ...]]:
    path = scenario_path_of(value, base_dir)
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    raw = absolute_paths(raw, path.parent)
    table = doc.get("vary", raw.pop("vary", None))
    raw.pop("vary", None)
    if table is None:
        raise _fail(source, "vary", f"'{path}' has no [vary] table and the spec gives none")
    parse_scenario(raw, source=str(path))  # the scenario itself is valid
    vary = parse_vary(raw, table, source)
    # one draw of every distribution must still be a valid scenario (a wrong type shows here)
    trial, _ = apply(raw, vary, np.random.default_rng(0))
    try:
        task = parse_scenario(trial, source=f"{source} (a drawn instance)").task
        check_task(task, robot_platform(task))
    except ScenarioError as exc:
        raise ScenarioError(f"{exc}; check the [vary] table") from None
    return raw, vary


def load_spec(
    value: str | Path,
    trials: int | None = None,
    mode: str | None = None,
    seed: int | None = None,
    obstacles: int | None = None,
) -> CampaignSpec:
    """A spec file, or a family's name; ``trials``, ``mode``, ``seed`` and ``obstacles`` over it."""
    p = Path(value)
    if p.is_file():
        try:
            doc = tomllib.loads(p.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"{p}: not valid TOML: {exc}") from None
        source, base_dir = str(p), p.parent
    elif str(value) in FAMILIES:
        doc, source, base_dir = {"campaign": {"family": str(value)}}, str(value), None
    else:
        raise ScenarioError(
            f"campaign spec not found: {p} (give a file, or a family: {', '.join(FAMILIES)})"
        )
    c = (
        dict(doc.get("campaign", {}))
        if isinstance(doc.get("campaign"), dict)
        else doc.get("campaign")
    )
    if isinstance(c, dict):
        for key, v in (
            ("trials", trials),
            ("mode", mode),
            ("seed", seed),
            ("obstacles", obstacles),
        ):
            if v is not None:
                c[key] = v
        doc = {**doc, "campaign": c}
    return spec_from_doc(doc, source, base_dir)
