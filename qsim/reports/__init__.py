"""Presentation: plots, the HTML report, terminal rendering, headline figures."""
