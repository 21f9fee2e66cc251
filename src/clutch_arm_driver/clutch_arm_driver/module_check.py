"""What a PowerCube module's firmware version and Config word mean for this driver; no I/O.

Read at configure, before any command: a module that acknowledges nothing (DISABLE_ACK) cannot
be driven by a driver that confirms every command by its reply, and a module whose watchdog is
already enabled would stop unless refreshed. Older firmware lacks the one-frame poll
(PosStateDio, 0x62, from version 0x2518): such modules are polled with two reads (position and
state word). SYNC_MOTION modules hold each motion until a START_MOVE broadcast.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

POS_STATE_DIO_SINCE = 0x2518


class ConfigFlag(enum.IntFlag):
    BRAKE_PRESENT = 0x08
    BRAKE_AT_POWERON = 0x10
    WATCHDOG_ENABLE = 0x1000000
    DISABLE_ACK = 0x4000000
    SYNC_MOTION = 0x8000000


POLL_POS_STATE_DIO = 'pos_state_dio'        # one GET 0x62 per module and cycle
POLL_POSITION_AND_STATE = 'position_and_state'   # GET 0x3C + GET 0x27


def config_flag_names(word: int) -> str:
    names = [f.name for f in ConfigFlag if word & f]
    return '|'.join(names) or 'none'


@dataclass(frozen=True)
class ModuleCheck:
    """The verdict on one module; `refusal` non-empty means configure must fail."""

    module_id: int
    version: int
    config_word: int
    refusal: str = ''
    poll: str = POLL_POS_STATE_DIO
    sync_motion: bool = False
    enable_watchdog: bool = False     # the driver sets WATCHDOG_ENABLE at configure
    notes: tuple[str, ...] = ()

    @property
    def watchdog(self) -> bool:
        """The module's watchdog is (or is about to be) enabled."""
        return self.enable_watchdog or bool(self.config_word & ConfigFlag.WATCHDOG_ENABLE)

    def values(self) -> dict[str, str]:
        """For the module's diagnostic status."""
        return {'firmware_version': f'0x{self.version:04X}',
                'config_word': f'0x{self.config_word:08X}',
                'config_flags': config_flag_names(self.config_word),
                'poll': self.poll, 'sync_motion': str(self.sync_motion),
                'module_watchdog': 'on' if self.watchdog else 'off',
                'module_notes': '; '.join(self.notes) or 'none'}


def check_module(module_id: int, version: int, config_word: int, *,
                 watchdog_period_s: float) -> ModuleCheck:
    """Refuse, fall back or go on, from what the module says about itself."""
    notes = []
    refusal = ''
    what = f'module {module_id} (firmware 0x{version:04X}, Config 0x{config_word:08X})'
    if config_word & ConfigFlag.DISABLE_ACK:
        refusal = (f'{what} has DISABLE_ACK set: it acknowledges no command, and this driver '
                   'confirms every command by its reply; clear the bit in the Config word '
                   '(0x39) and power-cycle the module')
    elif config_word & ConfigFlag.WATCHDOG_ENABLE and watchdog_period_s <= 0:
        refusal = (f'{what} has WATCHDOG_ENABLE set but watchdog_period_s is 0: unrefreshed, '
                   'the module would stop on its own; set watchdog_period_s (e.g. 0.04) or '
                   'clear the bit')
    poll = POLL_POS_STATE_DIO
    if version < POS_STATE_DIO_SINCE:
        poll = POLL_POSITION_AND_STATE
        notes.append(f'firmware before 0x{POS_STATE_DIO_SINCE:04X} has no PosStateDio (0x62): '
                     'polled by position (0x3C) and state word (0x27)')
    sync = bool(config_word & ConfigFlag.SYNC_MOTION)
    if sync:
        notes.append('SYNC_MOTION: every move is released with a START_MOVE broadcast')
    enable = watchdog_period_s > 0 and not config_word & ConfigFlag.WATCHDOG_ENABLE
    if enable:
        notes.append('watchdog enabled by the driver')
    return ModuleCheck(module_id, version, config_word, refusal, poll, sync, enable,
                       tuple(notes))
