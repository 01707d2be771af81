"""LMS formats as plugins (:mod:`.base`): collectors read a class (:class:`.moodle.MoodleCollector`,
:class:`.folder.FolderCollector`), exporters write a graded run (:mod:`.exporters`: grades.csv,
the Moodle worksheet and feedback-files ZIP, Gradescope results, the report); :mod:`.gradescope`
also packages and runs Gradescope's autograder."""
