"""``python -m cvtinfer``: the same command line as the ``cvtinfer`` script."""

from cvtinfer.cli import main

if __name__ == "__main__":
    main()
