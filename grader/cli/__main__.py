"""``python -m grader.cli``: the same as the ``grader`` command."""

from grader.cli import main

if __name__ == "__main__":  # not when a tool imports every module (the wheel test walks them all)
    main()
