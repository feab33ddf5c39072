"""Supervisory strategies of hybrids: rules, ECMS, dynamic programming, CS correction."""
