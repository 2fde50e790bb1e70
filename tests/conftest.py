"""Suite-wide set-up.

pymavlink picks MAVLink 1 or 2 once, when ``pymavlink.mavutil`` is first
imported, from the ``MAVLINK20`` environment variable. ``cuv_hil.mavlink`` sets
it for the product; a test module that imports mavutil directly could be
collected first, so the suite sets it here, before any test module is imported.
"""

import os

os.environ.setdefault("MAVLINK20", "1")
