"""``python -m graspkit.eval.protocols [overrides] [-m]``: ``graspkit evaluate``
(:func:`graspkit.eval.protocols.app.main`)."""

from graspkit.eval.protocols.app import main

if __name__ == "__main__":  # pragma: no cover
    main()
