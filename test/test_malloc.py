"""glibc's allocator settings the node makes (Linux with glibc, as every machine here)."""

import platform

import pytest

from wethair_ros import malloc

pytestmark = pytest.mark.skipif(platform.libc_ver()[0] != 'glibc', reason='glibc only')


def test_the_arenas_can_be_limited():
    assert malloc.limit_arenas(malloc.ARENAS)


def test_freed_small_blocks_go_back_to_the_system():
    blocks = [bytearray(512) for _ in range(200_000)]      # ~100 MB below mmap's threshold
    del blocks
    assert malloc.trim()
