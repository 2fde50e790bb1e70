"""The paper's experiments (Fig. 4, 5, 6/7) and ours beyond it, through the real HIL loop.

One module per experiment (``fig4``, ``fig5``, ``fig7``, ``consistency``, ``surfacing``,
``current``), each ``run(out_dir, quick, progress) -> dict`` of metrics and PNGs written;
``hil_trace`` runs one lockstep single-process HIL run and keeps what the plant and the
autopilot did each tick; ``metrics`` holds the numbers and the verdicts on the paper's
claims; ``plotting`` the figures; ``report`` the tables of ``docs/paper.md``.
"""
