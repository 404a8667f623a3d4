"""Semantic model files shipped with actimap (format: docs/semantic-model.md).

``paper.toml`` — the paper's Tables 1–3, the default model of the §5 simulations.
``household.toml`` — all nine furniture types and activities of DESIGN §3 with the shipped
recogniser's measured ``P(O|A)``: the model ``actimap run`` uses.
"""
