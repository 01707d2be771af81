"""LMS formats as plugins (:mod:`.base`, named in :mod:`.registry`): collectors read a class
(:class:`.moodle.MoodleCollector`, :class:`.folder.FolderCollector`), exporters write a graded run
(:mod:`.exporters`: grades.csv and the report; :mod:`.moodle`: the worksheet and the
feedback-files ZIP; :mod:`.gradescope`: results, and the autograder it packages and runs). They
share the run model of :mod:`grader.instructor.run`."""
