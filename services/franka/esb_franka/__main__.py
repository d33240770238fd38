import sys

from esb_franka.service import main

sys.exit(main())
