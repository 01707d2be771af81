"""The course as data: when homework opens, is due and closes, late penalties, extensions,
instructor overrides, and which submission counts. Plain data and arithmetic over times;
never GL, never the engine's renders. Times are aware datetimes in UTC inside, read and shown
in the course's time zone (:mod:`grader.course.clock`)."""
