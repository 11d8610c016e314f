"""The plan: its typed document (:mod:`.document`, :mod:`.read`), the MAVLink mission a
UAV flies from its slot (:mod:`.mission`), and the QGroundControl export (:mod:`.qgc`)."""
