"""``python -m planner.view``: the recording process of a :class:`planner.view.ServiceRecorder` (pickles on stdin)."""

from planner.view._service import child_main

if __name__ == "__main__":
    child_main()
