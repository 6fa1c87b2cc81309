# An operator's command to a vehicle's controller (issue 12, "operator control"): published
# on <ns>/operator (one vehicle) or /all/operator (every vehicle, as Crazyswarm2's all/),
# reliable and volatile (a command is for the controllers up now: one that starts later
# never acts on an old go), keep-last 10. `quadsafe go|abort|emergency` sends it; under
# rclpy the controller also offers <ns>/go, <ns>/abort, <ns>/emergency (std_srvs/Trigger).

uint8 GO=1         # arm (READY -> ARMED): take off and fly the verified plan
uint8 ABORT=2      # hover where it is, then land straight down (ABORTING -> LANDED)
uint8 EMERGENCY=3  # motors off (idle setpoint), latched

# header.stamp: when the operator sent it (the sender's clock) [s]; header.frame_id is
# unused (no frame: a command, not a measurement).
std_msgs/Header header

# One of the constants above; anything else is refused (and reported).
uint8 command

# Chosen by the sender, unique per command: the controller acts once per nonce (a
# re-delivered or duplicated command is ignored) and names it in controller_status.detail,
# which is the acknowledgement the CLI waits for.
uint64 nonce

# Who sent it (free text, for the log), e.g. "quadsafe go@host:pid".
string sender
