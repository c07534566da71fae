"""An experiment as a request or a file: the one schema `POST /api/experiments` and
`vgc experiment run FILE` both read (JSON, or TOML with the same keys).

Either a list of ``conditions`` (each a trial as ``POST /api/trials`` takes it, with
an optional label and comparison group) or a ``grid``: paths x controllers x gain
presets x error sources. ``to_experiment`` turns it into the core's ``Experiment``.

``noise`` left out means "typical" on the simulator (without it every repeat of a
condition gives the same score, and an interval of zero width says nothing about a
real arm) and none on a real robot (whose repeats differ by themselves).
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Literal

from pydantic import Field, ValidationError, model_validator

from vgc_core.errors import InvalidParameter
from vgc_core.experiment import REPEATS_MAX, Condition, Experiment
from vgc_core.plants import TYPICAL_NOISE, Noise

from .errors import InvalidRequest, validation_message
from .models import Finite, GainsIn, NoiseIn, PathIn, TrialCreate, _Strict

__all__ = ["ExperimentCreate", "ConditionIn", "GridIn", "GainPresetIn", "load_experiment_file",
           "EXPERIMENT_FILE_BYTES"]  # fmt: skip

EXPERIMENT_FILE_BYTES = 4_000_000
"""Largest experiment file read (the API's body limit is the server's own)."""
BUILT_IN_PRESETS = ("paper", "matched")


class GainPresetIn(_Strict):
    """Named gains for a grid: PID takes kp/ki/kd, VG k1/ki/k2 (or ``vg_gains``), from
    ``pid`` / ``vg`` when given (a tune job's two results), else from ``gains``."""

    name: str = Field(min_length=1, max_length=60)
    gains: GainsIn = GainsIn()
    pid: GainsIn | None = Field(None, description="PID's kp, ki, kd (instead of gains')")
    vg: GainsIn | None = Field(None, description="VG's k1, ki, k2 (instead of gains')")
    vg_gains: Literal["paper", "matched", "explicit"] | None = None


class GridIn(_Strict):
    """Every combination of these, one condition each."""

    paths: list[Literal["step", "line", "circle", "spiral"] | PathIn] = Field(
        min_length=1, max_length=20
    )
    controllers: list[Literal["pid", "vg"]] = Field(["pid", "vg"], min_length=1, max_length=2)
    gain_presets: list[Literal["paper", "matched"] | GainPresetIn] = Field(
        ["paper"], min_length=1, max_length=20,
        description="'paper' (Table 2), 'matched' (VG matched to the PID at the plan's mean "
        "|Lambda|) or named gains",
    )  # fmt: skip
    error_sources: list[Literal["encoder", "task"]] = Field(["encoder"], min_length=1,
                                                            max_length=2)  # fmt: skip
    duration_s: Finite | None = Field(None, description="trial length, s (default per path)")
    rate_hz: Finite = 1000.0


class ConditionIn(_Strict):
    label: str | None = Field(None, min_length=1, max_length=120)
    group: str | None = Field(
        None, max_length=120,
        description="conditions of one group that differ in the controller are compared "
        "(default: those whose trials are the same but for the controller and gains)",
    )  # fmt: skip
    trial: TrialCreate


class ExperimentCreate(_Strict):
    """An experiment to queue: conditions or a grid, repeated, in an order."""

    name: str = Field(min_length=1, max_length=200)
    conditions: list[ConditionIn] | None = Field(None, min_length=1, max_length=200)
    grid: GridIn | None = None
    repeats: int = Field(3, ge=1, le=REPEATS_MAX)
    order: Literal["randomized", "as_listed"] = "randomized"
    seed: int = Field(0, ge=0, lt=2**31, description="the order's and the noise's seed")
    noise: Literal["typical", "none"] | NoiseIn | None = Field(
        None,
        description="simulator only: 'typical' (the default there), 'none', or the values "
        "(their seed is replaced per repeat); a real robot takes only 'none'",
    )
    record: bool = True

    @model_validator(mode="after")
    def _one_source(self) -> ExperimentCreate:
        if (self.conditions is None) == (self.grid is None):
            raise ValueError("give either conditions or grid (exactly one)")
        return self

    def resolved_noise(self, simulated: bool) -> Noise | None:
        """The noise the runs get on this backend (InvalidParameter if not allowed)."""
        noise = self.noise
        if noise is None:
            return TYPICAL_NOISE if simulated else None
        if noise == "none":
            return None
        if not simulated:
            raise InvalidParameter(
                "noise", noise if isinstance(noise, str) else noise.model_dump(),
                "'none' on a real robot (its repeats differ by themselves)",
            )  # fmt: skip
        return TYPICAL_NOISE if noise == "typical" else noise.to_noise()

    def to_experiment(self, simulated: bool = True) -> Experiment:
        """The core's Experiment (InvalidParameter on a bad value or combination)."""
        conditions = self._grid_conditions() if self.grid is not None else self._listed()
        return Experiment(
            name=self.name, conditions=tuple(conditions), repeats=self.repeats,
            order=self.order, seed=self.seed, noise=self.resolved_noise(simulated),
        )  # fmt: skip

    def _listed(self) -> list[Condition]:
        out = []
        for i, c in enumerate(self.conditions or []):
            spec = c.trial.to_spec()
            label = c.label or f"{spec.controller.upper()} {spec.path} #{i + 1}"
            out.append(Condition(label, spec, c.group or ""))
        return out

    def _grid_conditions(self) -> list[Condition]:
        g = self.grid
        assert g is not None
        out = []
        for path in g.paths:
            path_in = PathIn(kind=path) if isinstance(path, str) else path
            for preset in g.gain_presets:
                name = preset if isinstance(preset, str) else preset.name
                for source in g.error_sources:
                    group = f"{path_in.kind}/{name}/{source}"
                    for controller in g.controllers:
                        trial = TrialCreate(
                            path=path_in, controller=controller,
                            gains=_preset_gains(preset, controller),
                            vg_gains=_preset_rule(preset, controller),
                            duration_s=g.duration_s, rate_hz=g.rate_hz, error_source=source,
                        )  # fmt: skip
                        label = " ".join(
                            [controller.upper(), path_in.kind, name]
                            + ([source] if len(g.error_sources) > 1 else [])
                        )
                        out.append(Condition(label, trial.to_spec(), group))
        return out


def _preset_gains(preset: str | GainPresetIn, controller: str) -> GainsIn:
    if isinstance(preset, str):
        return GainsIn()
    rule = _preset_rule(preset, controller)
    if controller == "pid" or rule == "matched":
        g = preset.pid or preset.gains
        return GainsIn(kp=g.kp, ki=g.ki, kd=g.kd)
    g = preset.vg or preset.gains
    return GainsIn(k1=g.k1, ki=g.ki, k2=g.k2)


def _preset_rule(
    preset: Literal["paper", "matched"] | GainPresetIn, controller: str
) -> Literal["paper", "matched", "explicit"] | None:
    if controller != "vg":
        return None
    if isinstance(preset, str):
        return preset  # 'paper' or 'matched'
    return preset.vg_gains


def parse_experiment(data: dict) -> ExperimentCreate:
    """An experiment from a decoded JSON/TOML document (InvalidRequest with the field)."""
    try:
        return ExperimentCreate.model_validate(data)
    except ValidationError as err:
        raise InvalidRequest(validation_message(err.errors())) from None


def load_experiment_file(path: str | Path) -> ExperimentCreate:
    """An experiment file, TOML (``.toml``) or JSON (anything else)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as err:
        raise InvalidParameter(
            "experiment file", str(p), f"a readable file ({err.strerror})"
        ) from None
    if len(raw) > EXPERIMENT_FILE_BYTES:
        raise InvalidParameter("experiment file", str(p),
                               f"at most {EXPERIMENT_FILE_BYTES // 1_000_000} MB")  # fmt: skip
    try:
        if p.suffix.lower() == ".toml":
            data = tomllib.loads(raw.decode("utf-8"))
        else:
            data = json.loads(raw)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as err:
        kind = "TOML" if p.suffix.lower() == ".toml" else "JSON"
        raise InvalidParameter("experiment file", str(p), f"valid {kind} ({err})") from None
    if not isinstance(data, dict):
        raise InvalidParameter("experiment file", str(p), "a table / object at the top")
    return parse_experiment(data)
