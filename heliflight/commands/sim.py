"""``heliflight sim``: offline closed-loop simulation (placeholder until the core lands)."""


def register(sub) -> None:
    p = sub.add_parser("sim", help="offline closed-loop simulation of a law on a plant")
    p.set_defaults(func=lambda args: 0)
