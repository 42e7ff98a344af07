"""``python -m viapoint``: the same command line as the ``viapoint`` script."""

if __name__ == "__main__":
    from viapoint.cli import main

    raise SystemExit(main())
