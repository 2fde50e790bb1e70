"""MAVLink transports, HIL message codec and GCS microservices.

pymavlink chooses its wire protocol once, when ``pymavlink.mavutil`` is first
imported: ``mavutil.set_dialect`` loads ``pymavlink.dialects.v20.*`` only if
``MAVLINK20`` is in the environment, otherwise the MAVLink 1 modules (which
cannot carry message ids > 255 or extension fields such as HIL_SENSOR.id).
Every module of this package that touches pymavlink imports this package
first, so the variable is set before any import of mavutil in this process.
Our own links also pack and parse with the v2 ``common`` dialect explicitly
(:mod:`cuv_hil.mavlink.connection`), so they do not depend on the order.
"""

import os

os.environ.setdefault("MAVLINK20", "1")
