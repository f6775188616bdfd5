"""What a scenario and a team are: frozen, validated specs (`specs`), every range and choice list as
data (`bounds`), the named teams and scenarios (`presets`) and the model's open choices as named
variants (`variants`).

The bottom layer: imports nothing from the rest of core (only the standard library)."""
