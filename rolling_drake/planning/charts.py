"""Second charts (placeholder, filled in below)."""


def needs_second_chart(pair, q_start, q_goal, options) -> bool:
    return False


def plan_in_second_chart(pair, q_start, q_goal, duration, options, report):
    raise NotImplementedError
