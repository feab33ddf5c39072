"""Powertrains as plug-ins: each module declares and sequences one powertrain."""
