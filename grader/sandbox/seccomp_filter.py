"""Write the grading kernel's seccomp filter, as a BPF program, to standard output.

Run by ``launch.py`` with the *system* interpreter (``/usr/bin/python3``), which has libseccomp's
bindings (Debian package ``python3-seccomp``); bubblewrap loads the program (``--seccomp FD``)
just before it starts the kernel. A deny list: every other system call is allowed.

- Calls that debug or read other processes, (un)mount or change namespaces, load kernel code,
  reach keyrings, BPF, perf events, io_uring or userfaultfd, or reconfigure the machine fail
  with EPERM (the kernel is not killed: Python raises PermissionError).
- ``clone`` with any namespace flag fails with EPERM; ``clone3``, whose flags a filter cannot
  see, fails with ENOSYS, so that glibc falls back to ``clone`` (threads and fork keep working).
- ``personality`` may only be queried (argument 0xffffffff): no turning ASLR off.
- ``socket`` and ``socketpair`` fail with EAFNOSUPPORT for every address family but AF_UNIX
  and AF_NETLINK: no IP, packet or other sockets; the ZMQ ``ipc`` sockets are AF_UNIX, and
  libzmq aborts the kernel when netlink is refused (it reads the interfaces at start). Netlink
  reaches only the kernel's own, empty network namespace.
- System calls of other ABIs (32-bit ``int 0x80``, x32) kill the process (libseccomp's
  default for a foreign architecture), so the list cannot be bypassed through them.
"""

from __future__ import annotations

import errno
import sys

import seccomp

DENIED = (
    # Other processes' memory and execution.
    "ptrace",
    "process_vm_readv",
    "process_vm_writev",
    "kcmp",
    "pidfd_getfd",
    # Mounts and namespaces.
    "mount",
    "umount2",
    "pivot_root",
    "chroot",
    "unshare",
    "setns",
    "open_tree",
    "move_mount",
    "fsopen",
    "fsconfig",
    "fsmount",
    "fspick",
    "mount_setattr",
    # Kernel interfaces with a record of privilege escalations.
    "keyctl",
    "add_key",
    "request_key",
    "bpf",
    "perf_event_open",
    "userfaultfd",
    "io_uring_setup",
    "io_uring_enter",
    "io_uring_register",
    "open_by_handle_at",
    "name_to_handle_at",
    # Kernel code and the machine itself.
    "kexec_load",
    "kexec_file_load",
    "init_module",
    "finit_module",
    "delete_module",
    "reboot",
    "swapon",
    "swapoff",
    "iopl",
    "ioperm",
    "acct",
    "quotactl",
    "syslog",
    "uselib",
    "vhangup",
)

NAMESPACE_FLAGS = (
    0x00020000,  # CLONE_NEWNS
    0x02000000,  # CLONE_NEWCGROUP
    0x04000000,  # CLONE_NEWUTS
    0x08000000,  # CLONE_NEWIPC
    0x10000000,  # CLONE_NEWUSER
    0x20000000,  # CLONE_NEWPID
    0x40000000,  # CLONE_NEWNET
    0x00000080,  # CLONE_NEWTIME
)
AF_UNIX, AF_NETLINK = 1, 16
ALLOWED_FAMILIES = (AF_UNIX, AF_NETLINK)
FAMILY_LIMIT = 64  # above every AF_* of Linux (AF_MAX is 46 in 6.x)
PERSONALITY_QUERY = 0xFFFFFFFF


def build() -> seccomp.SyscallFilter:
    """The filter described in the module's docstring."""
    flt = seccomp.SyscallFilter(defaction=seccomp.ALLOW)
    eperm = seccomp.ERRNO(errno.EPERM)
    for name in DENIED:
        flt.add_rule(eperm, name)
    for flag in NAMESPACE_FLAGS:
        flt.add_rule(eperm, "clone", seccomp.Arg(0, seccomp.MASKED_EQ, flag, flag))
    flt.add_rule(seccomp.ERRNO(errno.ENOSYS), "clone3")
    flt.add_rule(eperm, "personality", seccomp.Arg(0, seccomp.NE, PERSONALITY_QUERY))
    no_family = seccomp.ERRNO(errno.EAFNOSUPPORT)
    for name in ("socket", "socketpair"):
        for family in range(FAMILY_LIMIT):
            if family not in ALLOWED_FAMILIES:
                flt.add_rule(no_family, name, seccomp.Arg(0, seccomp.EQ, family))
        flt.add_rule(no_family, name, seccomp.Arg(0, seccomp.GE, FAMILY_LIMIT))
    return flt


def main() -> int:
    """Write the BPF program to standard output (a file or pipe)."""
    sys.stdout.flush()
    build().export_bpf(sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
