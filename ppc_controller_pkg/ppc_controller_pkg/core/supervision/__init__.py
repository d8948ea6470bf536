"""What the controller does with each event: the supervisor and everything it decides.

May import every other room. Goals (intake, admission, their funnel in each task space),
the reaction to a lost funnel and the safe hold, the bookkeeping of the sampled-data check,
log summaries, and the controller node's own parameters (``node_config``).
"""
