"""The exit codes of every hm440 command and node (README, "Exit codes"); no rclpy here,
so the command line reads them without loading ROS."""

OK = 0
FAILED = 1          # the run went wrong: a node died or was killed, a fail-safe without an injected
                    # fault, messages missing from a lockstep bag, a commanded shift that did not
                    # complete (without injected faults), a state that went non-finite, the TCU the
                    # lockstep plant waited for left (a recorder that left is a WARN: its own bag)
BAD_INPUT = 2       # a bad file, field, option or ROS parameter: nothing ran
UNTRUSTED = 3       # another plant or a second TCU on the domain: the run cannot be trusted
INTERRUPTED = 130   # Ctrl-C / SIGTERM: the outputs hold the run up to the stop
