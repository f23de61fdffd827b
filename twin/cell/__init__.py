"""The cell: its file (``spec``), the robot and tool catalogue (``catalogue``), its composed
MJCF scene (``compose``), checked loading (``load``) and the element names the code uses (``names``)."""
