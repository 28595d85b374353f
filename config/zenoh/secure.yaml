# Secure profile (`--secure DIR` on any node): every link is mutual TLS with certificates from
# the fleet's CA, and every node drops what the sender's certificate does not allow. The
# threat model, rolling a certificate, and what this does not cover: docs/security.md.
mode: peer
endpoint: tls/127.0.0.1:7447  # a tcp/ endpoint given to a node is taken as tls/ here
multicast_scouting: false
secure:
  # The files in DIR, as `vitagloc certs` writes them.
  certificate: cert.pem
  private_key: key.pem
  root_ca: ca.pem
  roster: fleet.yaml  # the fleet's members: whose writes this node accepts
  # Check a listener's host name against its certificate. Off: a certificate names a role,
  # not a host (robots move between addresses), and the access rules go by that name.
  verify_name: false
  # Every member of the fleet may subscribe, query and watch liveliness tokens here.
  read: ["vitagloc/**"]
  # What each role may write: `put` (publish), `liveliness` (declare tokens) and `queryable`
  # (declare and reply). `{robot}` is the robot named in the certificate (robot.R, sim.R).
  roles:
    robot:  # its drivers, and a camera node working for it wherever that runs
      put:
        - vitagloc/{robot}/odom
        - vitagloc/{robot}/imu
        - vitagloc/{robot}/fix
        - vitagloc/{robot}/marker
        - vitagloc/{robot}/camera/**
        - vitagloc/{robot}/status
      # Its own nodes' tokens only: never vitagloc/alive/serve/R, which tells a standby
      # service that R is served.
      liveliness:
        - vitagloc/alive/imu/{robot}
        - vitagloc/alive/encoders/{robot}
        - vitagloc/alive/capture/{robot}
        - vitagloc/alive/camera/{robot}
    sim:  # what a robot may, and the truth
      put:
        - vitagloc/{robot}/odom
        - vitagloc/{robot}/imu
        - vitagloc/{robot}/fix
        - vitagloc/{robot}/marker
        - vitagloc/{robot}/camera/**
        - vitagloc/{robot}/status
        - vitagloc/{robot}/sim/truth
      liveliness:
        - vitagloc/alive/imu/{robot}
        - vitagloc/alive/encoders/{robot}
        - vitagloc/alive/capture/{robot}
        - vitagloc/alive/camera/{robot}
        - vitagloc/alive/sim/{robot}
    service:
      put: ["vitagloc/*/pose", "vitagloc/*/status"]
      liveliness: ["vitagloc/alive/serve/*"]
      queryable: ["vitagloc/*/trajectory", "vitagloc/*/status", "vitagloc/map"]
    client: {}  # dashboards, viewers: read only
