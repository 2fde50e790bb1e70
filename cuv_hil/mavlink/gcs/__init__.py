"""Ground-station microservices: heartbeat, commands, parameters, missions, telemetry, signing.

Each service is a plain object, ``handle(msg, now_ns)`` and ``poll(now_ns)`` returning
the messages to send; :class:`~cuv_hil.mavlink.gcs.server.GcsServer` owns the link and
routes. The vehicle is injected through :class:`~cuv_hil.mavlink.gcs.vehicle.VehicleInterface`
and :class:`~cuv_hil.mavlink.gcs.vehicle.ParamStore`; nothing here imports the autopilot.
"""
