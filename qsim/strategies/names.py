"""The names of the supervisory strategies (``[control] strategy``), declared once.

A leaf module: the registry (:mod:`qsim.strategies.registry`) maps them to the strategy functions,
and the modules that must not import the strategies themselves use them from here — the rule
strategies and their compiled form (which pick a rule by name), the vehicle schema and the CLI.
"""

THERMOSTAT = "thermostat"
POWER_FOLLOWER = "power_follower"
ECMS = "ecms"
DP = "dp"

RULE_BASED = (THERMOSTAT, POWER_FOLLOWER)  # hysteresis rules: the initial-SOC iteration applies
NAMES = (*RULE_BASED, ECMS, DP)
