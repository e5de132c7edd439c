"""General Mamdani fuzzy engine, compiled to a fast lookup-table evaluator.

- :mod:`~controller.fuzzy.membership`: triangle, trapezoid, shoulders, gaussian, bell sets.
- :mod:`~controller.fuzzy.engine`: :class:`Variable`, :class:`Rule`, :class:`FuzzySystem` (AND=min,
  OR=max, implication min, aggregation max, exact continuous centroid).
- :mod:`~controller.fuzzy.compiled`: :func:`compile_system` -> :class:`CompiledFuzzy`, the table
  the control loop calls (~0.2-0.5 us per scalar call).
- :mod:`~controller.fuzzy.config`: TOML rule files (one rule base per joint), pydantic-validated;
  shipped files ``paper.toml`` (the paper's Table 3 controller) and ``fuzzy_pd.toml``.

Typical use in a controller::

    tables = load_compiled("paper")          # {"shoulder": CompiledFuzzy, "elbow": ...}
    u_flex, u_ext = tables["shoulder"].evaluate(e_rad)
"""

from controller.fuzzy.compiled import CompiledFuzzy, compile_system
from controller.fuzzy.config import (
    FUZZY_PD_FILE,
    PAPER_FILE,
    RuleFile,
    load_compiled,
    load_rule_file,
    rule_file_from_dict,
    system_from_dict,
)
from controller.fuzzy.engine import FuzzySystem, Rule, Variable
from controller.fuzzy.errors import (
    FuzzyConfigError,
    FuzzyDefinitionError,
    FuzzyInputError,
    RuleSyntaxError,
)
from controller.fuzzy.membership import (
    Bell,
    Gaussian,
    MembershipFunction,
    PiecewiseLinear,
    ShoulderLeft,
    ShoulderRight,
    Trapezoid,
    Triangle,
)

__all__ = [
    "FUZZY_PD_FILE",
    "PAPER_FILE",
    "Bell",
    "CompiledFuzzy",
    "FuzzyConfigError",
    "FuzzyDefinitionError",
    "FuzzyInputError",
    "FuzzySystem",
    "Gaussian",
    "MembershipFunction",
    "PiecewiseLinear",
    "Rule",
    "RuleFile",
    "RuleSyntaxError",
    "ShoulderLeft",
    "ShoulderRight",
    "Trapezoid",
    "Triangle",
    "Variable",
    "compile_system",
    "load_compiled",
    "load_rule_file",
    "rule_file_from_dict",
    "system_from_dict",
]
