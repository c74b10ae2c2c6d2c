"""The comparison file: its validated spec and one-line error messages."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Annotated, Any

from pydantic import BaseModel, Field, ValidationError, field_validator

from usvgnc._validation import LAX, MAX_NESTING, STRICT, clean, first_error, nesting_depth, one_line
from usvgnc.errors import ConfigError
from usvgnc.experiments import trials
from usvgnc.experiments.compare.suite import SUITE
from usvgnc.guidance import LAWS
from usvgnc.vehicles import PLANTS


class CompareSpec(BaseModel):
    """A comparison file, validated (see the module docstring).

    ``laws``: law name -> its parameter table (empty: the law's defaults); a list of names
    is read as tables of defaults. ``base`` and ``overrides`` hold dotted scenario keys.
    None: every registered law / plant, the whole suite.
    """

    model_config = STRICT

    description: str = Field("", max_length=10_000)
    laws: dict[str, dict[str, Any]] | None = None
    plants: Annotated[tuple[str, ...], LAX] | None = Field(None, min_length=1, max_length=100)
    scenarios: Annotated[tuple[str, ...], LAX] | None = Field(None, min_length=1,
                                                             max_length=1000)
    replicates: int = Field(3, ge=1, le=1000, description="seeds of each noisy scenario, 1 to "
                                                          "1000")
    seed: int = Field(0, ge=0, le=2**63 - 1, description="SeedSequence seed of the replicates")
    uturns: int = Field(6, ge=1, le=50, description="inversions of the line trials, 1 to 50")
    bell_legs: int = Field(trials.BELL_LEGS, ge=1, le=20, description="bell traversals, 1 to "
                                                                      "20")
    base: dict[str, Any] = {}
    overrides: dict[str, dict[str, Any]] = {}

    @field_validator("laws", mode="before")
    @classmethod
    def _law_list(cls, value):
        if isinstance(value, list | tuple):
            if not value:
                raise ValueError("needs at least one law")
            if not all(isinstance(v, str) for v in value):
                raise ValueError("needs a list of law names or [laws.<name>] tables")
            twice = sorted({v for v in value if list(value).count(v) > 1})
            if twice:
                raise ValueError(f"{', '.join(map(repr, twice))} listed twice")
            return {name: {} for name in value}
        if isinstance(value, Mapping):
            if not value:
                raise ValueError("needs at least one law")
            return value
        raise ValueError("needs a list of law names or [laws.<name>] tables")

    @property
    def law_names(self) -> tuple[str, ...]:
        """The laws compared, in file order (default: registration order)."""
        return tuple(self.laws) if self.laws is not None else tuple(LAWS)

    @property
    def plant_names(self) -> tuple[str, ...]:
        return self.plants if self.plants is not None else tuple(PLANTS)

    @property
    def scenario_names(self) -> tuple[str, ...]:
        return self.scenarios if self.scenarios is not None else tuple(SUITE)

    def law_params(self, law: str) -> dict[str, Any]:
        """The ``[laws.<law>]`` table (empty: the law's defaults)."""
        return dict((self.laws or {}).get(law, {}))


def _flatten(table: Mapping, prefix: str = "") -> dict:
    """``{"guidance": {"k1": 1}}`` -> ``{"guidance.k1": 1}`` (leaves are non-tables)."""
    out = {}
    for key, value in table.items():
        if isinstance(value, Mapping):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _restructure(data: Mapping) -> dict:
    data = dict(data)
    if isinstance(data.get("base"), Mapping):
        data["base"] = _flatten(data["base"])
    if isinstance(data.get("overrides"), Mapping):
        data["overrides"] = {k: _flatten(v) if isinstance(v, Mapping) else v
                             for k, v in data["overrides"].items()}
    return data


def _format_error(source: str, exc: ValidationError, prefix: tuple = ()) -> str:
    """One line ``SOURCE: dotted.key: problem`` from the first pydantic error."""
    err, parts, msg = first_error(exc, prefix)
    if parts[:1] == ["laws"] and len(parts) == 2 and err["type"] == "dict_type":
        msg = "needs a table of the law's parameters"
    return one_line(source, parts, msg)


def _known(source: str, what: str, names: Sequence[str], registry: Iterable[str],
           label: str) -> None:
    registry = tuple(registry)
    seen = set()
    for name in names:
        if name not in registry:
            raise ConfigError(clean(f"{source}: {what}.{name}: unknown {label} (known: "
                                    f"{', '.join(registry)})"))
        if name in seen:
            raise ConfigError(clean(f"{source}: {what}.{name}: listed twice"))
        seen.add(name)


def parse_compare(data: Mapping, source: str = "<comparison>") -> CompareSpec:
    """Validate a comparison mapping; raise :class:`ConfigError` with one line on error.

    Types are strict (no string is read as a number) and nesting is limited to 32 levels;
    the law tables are validated by each law's own section, and the scenarios with the
    comparison's ``base`` and ``overrides`` by the scenario validation when they are built.
    """
    source = clean(source, 500)
    deep = nesting_depth(data)
    if deep is not None:
        raise ConfigError(one_line(source, deep, f"nested deeper than {MAX_NESTING} levels"))
    try:
        spec = CompareSpec.model_validate(_restructure(data))
    except ValidationError as exc:
        raise ConfigError(_format_error(source, exc)) from None
    _known(source, "laws", spec.law_names, LAWS, "guidance law")
    _known(source, "plants", spec.plant_names, PLANTS, "plant")
    _known(source, "scenarios", spec.scenario_names, SUITE, "scenario")
    for name in spec.overrides:
        if name not in spec.scenario_names:
            raise ConfigError(clean(f"{source}: overrides.{name}: not a scenario of this "
                                    f"comparison ({', '.join(spec.scenario_names)})"))
    for law in spec.law_names:
        try:
            LAWS[law].section.model_validate(spec.law_params(law))
        except ValidationError as exc:
            raise ConfigError(_format_error(source, exc, ("laws", law))) from None
    return spec
