"""The standard-library module names of every CPython an FMU of ours may run in (3.10 to 3.13,
fmu_build/native/python_runtime.c), as data: what a user's law may import inside an FMU does not
depend on the interpreter that builds it (fmu_build/user_controller.py).

Source: sys.stdlib_module_names of CPython 3.10.13, 3.11.7, 3.12.1, 3.13.0 (pyenv builds), read with
`python3 -c "import sys; print(sorted(sys.stdlib_module_names))"`; tests/test_user_controller.py
reads it again from every such interpreter it finds and compares.
"""

SUPPORTED_PYTHONS = ((3, 10), (3, 11), (3, 12), (3, 13))

# In every one of them: a module a law may import.
IN_EVERY_VERSION = frozenset((
    '__future__', '_abc', '_aix_support', '_ast', '_asyncio', '_bisect', '_blake2', '_bz2',
    '_codecs', '_codecs_cn', '_codecs_hk', '_codecs_iso2022', '_codecs_jp', '_codecs_kr',
    '_codecs_tw', '_collections', '_collections_abc', '_compat_pickle', '_compression',
    '_contextvars', '_csv', '_ctypes', '_curses', '_curses_panel', '_datetime', '_dbm', '_decimal',
    '_elementtree', '_frozen_importlib', '_frozen_importlib_external', '_functools', '_gdbm',
    '_hashlib', '_heapq', '_imp', '_io', '_json', '_locale', '_lsprof', '_lzma', '_markupbase',
    '_md5', '_multibytecodec', '_multiprocessing', '_opcode', '_operator', '_osx_support',
    '_overlapped', '_pickle', '_posixshmem', '_posixsubprocess', '_py_abc', '_pydecimal', '_pyio',
    '_queue', '_random', '_scproxy', '_sha1', '_sha3', '_signal', '_sitebuiltins', '_socket',
    '_sqlite3', '_sre', '_ssl', '_stat', '_statistics', '_string', '_strptime', '_struct',
    '_symtable', '_thread', '_threading_local', '_tkinter', '_tracemalloc', '_uuid', '_warnings',
    '_weakref', '_weakrefset', '_winapi', '_zoneinfo', 'abc', 'antigravity', 'argparse', 'array',
    'ast', 'asyncio', 'atexit', 'base64', 'bdb', 'binascii', 'bisect', 'builtins', 'bz2',
    'cProfile', 'calendar', 'cmath', 'cmd', 'code', 'codecs', 'codeop', 'collections', 'colorsys',
    'compileall', 'concurrent', 'configparser', 'contextlib', 'contextvars', 'copy', 'copyreg',
    'csv', 'ctypes', 'curses', 'dataclasses', 'datetime', 'dbm', 'decimal', 'difflib', 'dis',
    'doctest', 'email', 'encodings', 'ensurepip', 'enum', 'errno', 'faulthandler', 'fcntl',
    'filecmp', 'fileinput', 'fnmatch', 'fractions', 'ftplib', 'functools', 'gc', 'genericpath',
    'getopt', 'getpass', 'gettext', 'glob', 'graphlib', 'grp', 'gzip', 'hashlib', 'heapq', 'hmac',
    'html', 'http', 'idlelib', 'imaplib', 'importlib', 'inspect', 'io', 'ipaddress', 'itertools',
    'json', 'keyword', 'linecache', 'locale', 'logging', 'lzma', 'mailbox', 'marshal', 'math',
    'mimetypes', 'mmap', 'modulefinder', 'msvcrt', 'multiprocessing', 'netrc', 'nt', 'ntpath',
    'nturl2path', 'numbers', 'opcode', 'operator', 'optparse', 'os', 'pathlib', 'pdb', 'pickle',
    'pickletools', 'pkgutil', 'platform', 'plistlib', 'poplib', 'posix', 'posixpath', 'pprint',
    'profile', 'pstats', 'pty', 'pwd', 'py_compile', 'pyclbr', 'pydoc', 'pydoc_data', 'pyexpat',
    'queue', 'quopri', 'random', 're', 'readline', 'reprlib', 'resource', 'rlcompleter', 'runpy',
    'sched', 'secrets', 'select', 'selectors', 'shelve', 'shlex', 'shutil', 'signal', 'site',
    'smtplib', 'socket', 'socketserver', 'sqlite3', 'sre_compile', 'sre_constants', 'sre_parse',
    'ssl', 'stat', 'statistics', 'string', 'stringprep', 'struct', 'subprocess', 'symtable', 'sys',
    'sysconfig', 'syslog', 'tabnanny', 'tarfile', 'tempfile', 'termios', 'textwrap', 'this',
    'threading', 'time', 'timeit', 'tkinter', 'token', 'tokenize', 'trace', 'traceback',
    'tracemalloc', 'tty', 'turtle', 'turtledemo', 'types', 'typing', 'unicodedata', 'unittest',
    'urllib', 'uuid', 'venv', 'warnings', 'wave', 'weakref', 'webbrowser', 'winreg', 'winsound',
    'wsgiref', 'xml', 'xmlrpc', 'zipapp', 'zipfile', 'zipimport', 'zlib', 'zoneinfo',
))

# In some of them only (removed: asynchat ... 3.12, cgi ... 3.13; added: tomllib 3.11, _pyrepl
# 3.13; private ones): a law may not import them (the FMU would fail in the others), nor be named
# as one of them (in those versions it would shadow the standard library's, or be shadowed).
IN_SOME_VERSIONS = frozenset((
    '_android_support', '_bootsubprocess', '_colorize', '_crypt', '_interpchannels',
    '_interpqueues', '_interpreters', '_ios_support', '_msi', '_opcode_metadata', '_pydatetime',
    '_pylong', '_pyrepl', '_sha2', '_sha256', '_sha512', '_suggestions', '_sysconfig', '_tokenize',
    '_typing', '_wmi', 'aifc', 'asynchat', 'asyncore', 'audioop', 'binhex', 'cgi', 'cgitb', 'chunk',
    'crypt', 'distutils', 'imghdr', 'imp', 'lib2to3', 'mailcap', 'msilib', 'nis', 'nntplib',
    'ossaudiodev', 'pipes', 'smtpd', 'sndhdr', 'spwd', 'sunau', 'telnetlib', 'tomllib', 'uu',
    'xdrlib',
))

IN_ANY_VERSION = IN_EVERY_VERSION | IN_SOME_VERSIONS
