"""Writing output files atomically, one file or a whole set of them, and trusting
nothing found in an output folder that smcde did not write.

One file: a temporary file in the same folder, then a rename, so the destination
either keeps its old content or gets the complete new one. A set of files
(:func:`output_set`): every file of the set is written under a temporary name
first and the renames happen together at the end, with Ctrl-C and SIGTERM held
back, so an interruption leaves either the old set or the new one. Files of an
earlier run that the new set does not rewrite are removed then, but only files
smcde wrote (listed in the folder's sealed ``.smcde-files.json``, and still the
very file it wrote); a user's files stay.

Every temporary name starts with :data:`TEMP_PREFIX`, so leftovers of a process
that was killed (SIGKILL) can be recognised and removed by the next run
(:func:`recover`), which also completes a set whose renames had begun.

Trust (:mod:`smcde.files.seal`): the file list and the commit journal are sealed
with this user's key; a bookkeeping file that is a link, a hard link, another
user's, unsealed, or that names anything but a plain file of the folder is
refused with one line and nothing is touched. A locked folder is written through
the descriptor opened when it was locked (:mod:`smcde.files.held`), so renaming
or replacing it mid-run cannot redirect the outputs.
"""

from .atomic import atomic_write_text, atomic_write_with, atomic_writer
from .book import FILES_MANIFEST, JOURNAL, TEMP_PREFIX, smcde_files, start_run
from .held import via
from .seal import plain_name, untrusted_reason
from .sets import output_set, recover

__all__ = ["atomic_write_text", "atomic_writer", "atomic_write_with", "output_set",
           "start_run", "recover", "smcde_files", "via", "plain_name", "untrusted_reason",
           "TEMP_PREFIX", "FILES_MANIFEST", "JOURNAL"]
