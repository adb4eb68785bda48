"""Recoveries: what the loop flies when the planner stops, before it lands (Nav2's behaviour
server in spirit: spin, back up, ...). Registered under ``mononav.recoveries``:

- ``yaw-scan`` (:mod:`.yaw_scan`): yaw in place to look sideways, so the map learns the sides;
- ``back-off`` (:mod:`.back_off`): fly back along the flown path (known free) at slow speed;
- ``escape-margin`` (:mod:`.escape_margin`): leave a start inside the clearance margin toward
  increasing clearance.

Each checks its own path against the map (:mod:`.motion`) exactly as its setpoints fly it.
"""
