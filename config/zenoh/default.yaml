# Zenoh profile: peers on loopback, no multicast scouting.
# `serve` listens on `endpoint`; every other node (sim, drivers, viewers) connects to it.
# --listen / --connect on the command line replace these for one node; --zenoh-config FILE
# starts from a native Zenoh JSON5 configuration instead.
mode: peer
endpoint: tcp/127.0.0.1:7447
multicast_scouting: false
