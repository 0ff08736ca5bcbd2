"""Training: the data and the fitting behind every shipped artefact.

Owns exploratory data collection (``collect``, ``explore``), dynamics windows
(``windows``), M2 and M3 training and their held-out accuracy (``train_models``,
``accuracy``), the camera classifier's training (``train_perception``; its capture,
``perception_capture``, and its measurements, ``perception_quality``) and SB3 selector
training (``train_selector``). May import layers 0-7; nothing above (not ``eval``).
"""
